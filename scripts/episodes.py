"""Episodes needed to reach the goal: pug vs a uniformly random policy, on the same
Gymnasium env (docs/api.md, "Measured").

For each bundled scenario, the env is `pug.gym.ScenarioEnv(scenario)`; an episode
reaches the goal when the env terminates with every goal's veracity at the threshold
(`info["achieved"]`). pug acts in that very env through its action vector (the small
`EnvWorld` below, a user-written `pug.World`), starts with no skills and learns
analytically (paper §4), keeping what it learned from one episode to the next; the
random policy samples the action space, seeded. For Pendulum-v1 (scenarios/pendulum.pug,
the `gym` world) pug runs twice: learning from scratch, and with the hand-written skills
of kb/pendulum-skills.pug.

    python scripts/episodes.py [--episodes N] [--seed S] [--only NAME ...]

prints a Markdown table: for pug, the first episode that reached the goal (or "none in
N"); on an env whose start is drawn from the seed (Pendulum-v1; the approach family,
whose every reset draws a new instance), over --starts fresh learners,
each from its own seed; for the random policy, its first episode at the goal and how many
of the N episodes got there. Everything is seeded: two runs print the same table.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import pug
import pug.gym

VARIED = ("pendulum", "families/approach")  # whose start depends on the seed: a new one each episode
SCENARIOS = (
    "approach",
    "turn-and-approach",
    "avoid-obstacles",
    "cart",
    "door",
    "room",
    "families/approach",
    "pendulum",
)


class EnvWorld(pug.World):
    """pug acting in a ScenarioEnv: controls become its action vector, one env.step a cycle."""

    def __init__(self, env: pug.gym.ScenarioEnv, seed: int) -> None:
        self.env, self.seed = env, seed
        self.reset()

    def reset(self):
        self.env.reset(seed=self.seed)
        self.seed += 1
        self.action = np.zeros(self.env.action_space.shape, dtype=np.float32)
        self.achieved = self.ended = False

    def perceive(self):
        return self.env.world.perceive()  # what the env's observation vector is made of

    def act(self, controls):
        for k, name in enumerate(self.env.action_names):
            ident, attr = name.split(".", 1)
            self.action[k] = controls.get((ident, attr), 0.0)

    def step(self):
        _obs, _reward, terminated, truncated, info = self.env.step(self.action)
        self.achieved = self.achieved or info["achieved"]
        self.ended = terminated or truncated

    def out_of_fuel(self):
        return self.ended and not self.achieved  # the env ended the episode

    stop_reason = "the env ended the episode"


def pug_episodes(name: str, episodes: int, seed: int, extra=(), learn=True) -> int | None:
    """The first episode (from 1) in which pug reached the goal, learning from scratch
    and keeping what it learned between episodes; None if it did not in `episodes`."""
    env = pug.gym.ScenarioEnv(name, kb=extra)
    agent = pug.Agent(env.kb, scenario=env.scenario, world=EnvWorld(env, seed), learn=learn)
    for episode in range(1, episodes + 1):
        if episode > 1:
            agent.reset()
        if agent.run().achieved:
            return episode
    return None


def random_episodes(name: str, episodes: int, seed: int) -> list[bool]:
    env = pug.gym.ScenarioEnv(name)
    env.action_space.seed(seed)
    outcomes = []
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        done = False
        info = {"achieved": False}
        while not done:
            _o, _r, terminated, truncated, info = env.step(env.action_space.sample())
            done = terminated or truncated
        outcomes.append(bool(info["achieved"]))
    return outcomes


def first(outcomes: list[bool], episodes: int) -> str:
    return str(outcomes.index(True) + 1) if True in outcomes else f"none in {episodes}"


def over_starts(found: list[int | None], episodes: int) -> str:
    """'1' for one start; else how many starts needed how many episodes."""
    if len(found) == 1:
        return str(found[0]) if found[0] is not None else f"none in {episodes}"
    counts = {k: found.count(k) for k in sorted(set(found), key=lambda k: (k is None, k or 0))}
    parts = [f"{'none in ' + str(episodes) if k is None else k}: {n}" for k, n in counts.items()]
    return f"over {len(found)} starts, {', '.join(parts)}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=100, help="episodes per agent (default 100)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--starts", type=int, default=50, help="fresh pug learners on a seeded env (default 50)")
    parser.add_argument("--only", nargs="*", default=SCENARIOS, help="scenarios to measure")
    args = parser.parse_args()
    print("| env | pug: first episode at the goal | random policy: first episode | random: episodes at the goal |")
    print("|---|---|---|---|")
    for name in args.only:
        t0 = time.process_time()
        starts = args.starts if name in VARIED else 1  # the others start the same whatever the seed
        seeds = [args.seed + 1000 * k for k in range(starts)]
        pug_cell = over_starts([pug_episodes(name, args.episodes, s) for s in seeds], args.episodes)
        if name == "pendulum":
            skills = [
                pug_episodes(name, args.episodes, s, [pug.bundled("kb/pendulum-skills.pug")], False) for s in seeds
            ]
            pug_cell = f"learning: {pug_cell}; hand-written skills: {over_starts(skills, args.episodes)}"
        rand = random_episodes(name, args.episodes, args.seed)
        label = "Pendulum-v1 (scenarios/pendulum.pug)" if name == "pendulum" else f"ScenarioEnv({name!r})"
        if name in VARIED and name != "pendulum":
            label += ", a new instance each episode"
        print(f"| {label} | {pug_cell} | {first(rand, args.episodes)} | {sum(rand)} / {len(rand)} |", flush=True)
        print(f"  ({name}: {time.process_time() - t0:.1f} cpu s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
