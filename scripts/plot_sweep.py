"""Plot the outcomes of sweeps (docs/sweeps.md): one panel per results folder.

    python scripts/plot_sweep.py OUT.png RESULTS_DIR [RESULTS_DIR ...]

Each panel shows how many cycles the instances took to reach their goals (a
histogram), the failures as red marks at the cycle they stopped, and the success rate
and collision count in the title. Reads RESULTS_DIR/results.jsonl as `pug sweep -o`
writes it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def load(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "results.jsonl").read_text().splitlines()]


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    out, folders = Path(argv[0]), [Path(a) for a in argv[1:]]
    fig = Figure(figsize=(5.5 * len(folders), 4.0), layout="constrained")
    FigureCanvasAgg(fig)
    for k, folder in enumerate(folders):
        rows = load(folder)
        ax = fig.add_subplot(1, len(folders), k + 1)
        done = [r["cycles"] for r in rows if r["achieved"]]
        failed = [r["cycles"] for r in rows if not r["achieved"]]
        ax.hist(done, bins=40, color="#3b6fb6", label=f"achieved ({len(done)})")
        if failed:
            ax.plot(failed, [0.5] * len(failed), "v", color="#c0392b", label=f"not achieved ({len(failed)})")
        collisions = sum(r["collisions"] for r in rows)
        rate = 100.0 * len(done) / len(rows)
        ax.set_title(f"{folder.name}: {rate:.1f}% achieved, {collisions} collisions", fontsize=10)
        ax.set_xlabel("cycles to the goal")
        ax.set_ylabel("instances")
        ax.legend(fontsize=8)
    fig.savefig(out, dpi=110)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
