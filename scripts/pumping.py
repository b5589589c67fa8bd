"""The figures of docs/api.md's "Energy pumping" and "Pendulum-v1 held upright":

1. Pendulum-v1 caught from a small angle (scenarios/pendulum.pug, seeds 0..N-1), one
   episode each: learning from scratch, and with the hand-written skills.
2. Pendulum-v1 swung up from hanging (theta = pi + U(-0.3, 0.3), at rest), learning
   from scratch, 1000-step episodes: how many reach the goal, in how many cycles, and
   how many within Pendulum-v1's own 200 steps.
3. MountainCarContinuous-v0 (tests/gym/mountain-car.pug) learning from scratch, with
   pug's stuck rule as it is and relaxed (pug.stops.STUCK_CYCLES).

    python scripts/pumping.py [--n 50]

Seeded throughout: two runs print the same figures. Needs pug[gym].
"""

from __future__ import annotations

import argparse
import math
import random
from pathlib import Path

import gymnasium
import numpy as np

import pug
import pug.gym
import pug.stops

MOUNTAIN_CAR = Path(__file__).resolve().parent.parent / "tests" / "gym" / "mountain-car.pug"


class Hanging(gymnasium.Wrapper):
    def __init__(self, env, offset: float) -> None:
        super().__init__(env)
        self.offset = offset

    def reset(self, **kwargs):
        self.env.reset(**kwargs)
        self.env.unwrapped.state = np.array([math.pi + self.offset, 0.0])
        return self.env.unwrapped._get_obs(), {}


def pendulum(env, seed=None, skills=False, max_cycles=None):
    extra = [pug.bundled("kb/pendulum-skills.pug")] if skills else []
    kb = pug.load(pug.bundled("scenarios/pendulum.pug"), *extra)
    world = pug.gym.env_world(kb, env, seed=seed)
    return pug.Agent(kb, world=world, learn=not skills, max_cycles=max_cycles).run()


def summary(results) -> str:
    cycles = sorted(r.cycles for r in results if r.achieved)
    if not cycles:
        return f"0 of {len(results)}"
    return f"{len(cycles)} of {len(results)}, cycles {cycles[0]}-{cycles[-1]} (median {cycles[len(cycles) // 2]})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=50, help="starts per measurement (default 50)")
    args = parser.parse_args()
    for skills in (False, True):
        runs = [pendulum(gymnasium.make("Pendulum-v1"), seed=s, skills=skills) for s in range(args.n)]
        label = "hand-written skills" if skills else "learning from scratch"
        print(f"Pendulum-v1 from a small angle, {label}: {summary(runs)}")
        for s, r in enumerate(runs):
            if not r.achieved:
                print(f"  seed {s}: {r.reason} at cycle {r.cycles}")
    rng = random.Random(0)
    swings = []
    for _ in range(args.n):
        env = Hanging(gymnasium.make("Pendulum-v1", max_episode_steps=1000), rng.uniform(-0.3, 0.3))
        swings.append(pendulum(env, max_cycles=1000))
    within = sum(r.achieved and r.cycles <= 200 for r in swings)
    print(f"Pendulum-v1 from hanging, learning from scratch: {summary(swings)}; within 200 steps: {within}")
    for relaxed in (False, True):
        if relaxed:
            pug.stops.STUCK_CYCLES = 10**6
        agent = pug.Agent(pug.load(MOUNTAIN_CAR))
        r = agent.run()
        xs = [h["C1"]["position"] for h in agent.world.history]
        rule = "stuck rule relaxed" if relaxed else "stuck rule as it is"
        print(
            f"MountainCarContinuous-v0, {rule}: achieved {r.achieved} at cycle {r.cycles} ({r.reason}); "
            f"positions {min(xs):.2f} to {max(xs):.2f}"
        )


if __name__ == "__main__":
    main()
