"""Benchmark: the obstacle demo end to end (learning from scratch), and how many
mental-simulation states per second the planner evaluates.

    python benchmarks/bench_plan.py

Target (issue 4): avoid-obstacles under 2 s end to end on this machine. Prints the
best of three runs of the agent alone, and of the whole `pug run` command (process
start, imports, loading and the run).
"""

from __future__ import annotations

import subprocess
import sys
import time

from pug.session import bundled, make_session


def agent_run(name: str, kbs=(), learn: bool = True):
    session = make_session(bundled(f"scenarios/{name}.pug"), [bundled(k) for k in kbs], learn=learn)
    start = time.perf_counter()
    result = session.agent.run()
    return time.perf_counter() - start, result, session.agent.motion.simulator.states_simulated


def main() -> None:
    print(f"{'scenario':<34} {'agent s':>8} {'cycles':>7} {'states':>7} {'states/s':>9}")
    for label, name, kbs, learn in [
        ("avoid-obstacles (learning)", "avoid-obstacles", (), True),
        ("avoid-obstacles (hand skills)", "avoid-obstacles", ("kb/rover-skills.pug",), False),
        ("turn-and-approach (learning)", "turn-and-approach", (), True),
        ("approach (learning)", "approach", (), True),
    ]:
        best = min((agent_run(name, kbs, learn) for _ in range(3)), key=lambda r: r[0])
        seconds, result, states = best
        rate = states / seconds if states else 0.0
        print(f"{label:<34} {seconds:8.2f} {result.cycles:7d} {states:7d} {rate:9.0f}")
    walls = []
    for _ in range(3):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pug.cli", "run", "-q"], check=True)
        walls.append(time.perf_counter() - start)
    print(f"pug run (the obstacle demo), whole command: {min(walls):.2f} s (best of 3; target < 2 s)")


if __name__ == "__main__":
    main()
