"""ScenarioEnv step rate (run on demand: python benchmarks/bench_gym.py [--seconds S]).

Steps a second of `pug.gym.ScenarioEnv` under a seeded random policy, for each bundled
scenario: one step is act + the world's step + perceive + belief inference (for the
reward and the goal test) + building the observation. Needs pug[gym].
"""

from __future__ import annotations

import argparse
import time

import pug
import pug.gym


def rate(name: str, seconds: float) -> float:
    env = pug.gym.ScenarioEnv(pug.bundled(f"scenarios/{name}.pug"))
    env.reset(seed=0)
    env.action_space.seed(0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        _obs, _reward, terminated, truncated, _info = env.step(env.action_space.sample())
        steps += 1
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="per scenario (default 2)")
    args = parser.parse_args()
    for path in sorted(pug.bundled("scenarios").glob("*.pug")):
        print(f"{path.stem:20s} {rate(path.stem, args.seconds):8.0f} steps/s")


if __name__ == "__main__":
    main()
