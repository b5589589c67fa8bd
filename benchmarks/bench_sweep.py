"""Benchmark: instances per second of each scenario family, and the speed-up of two
local workers over one on the same sweep.

    python benchmarks/bench_sweep.py [N]

Target (issue 6): 2 workers >= 1.7x faster than 1 on this 2-core machine.
"""

from __future__ import annotations

import sys
import time

from pug.session import bundled
from pug.sweep import Spec, sweep


def timed(spec: Spec, n: int, workers: int) -> tuple[float, list[dict]]:
    start = time.perf_counter()
    rows = sweep(spec, n, workers=workers)
    return time.perf_counter() - start, rows


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 40
    print(f"{'family':<10} {'N':>5} {'1 worker s':>11} {'2 workers s':>12} {'speed-up':>9} {'inst/s (2)':>11}")
    for family in ("approach", "obstacles"):
        spec = Spec(str(bundled(f"scenarios/families/{family}.pug")), seed=1000)
        count = n * 5 if family == "approach" else n
        one, rows1 = timed(spec, count, 1)
        two, rows2 = timed(spec, count, 2)
        same = [{k: v for k, v in r.items() if k != "wall_s"} for r in rows1] == [
            {k: v for k, v in r.items() if k != "wall_s"} for r in rows2
        ]
        print(
            f"{family:<10} {count:5d} {one:11.1f} {two:12.1f} {one / two:9.2f} {count / two:11.1f}"
            f"{'' if same else '  (results differ!)'}"
        )


if __name__ == "__main__":
    main()
