"""Plot the outcomes of sweeps (docs/sweeps.md): one row of three panels per results folder.

    python scripts/plot_sweep.py OUT.png RESULTS_DIR [RESULTS_DIR ...]

For each folder (a family's sweep, as `pug sweep -o` writes it; a sweep stopped early
has its rows in finishing order, which is fine here):

* **outcomes**: how many instances reached their goals cleanly, and every other one
  counted by its cause (`pug.sweep.cause`: a stop reason without its particulars, or
  "collision" for one that reached its goals but touched an obstacle; a failure that
  also touched one says so beside its count);
* **closest approach**: the distribution of each instance's smallest surface-to-surface
  gap to an obstacle (a log count, so single close passes show), with the margin plans
  should keep (0.05) and contact (0) marked;
  instances of a family without obstacles have no gap and leave the panel empty;
* **cycles**: how many cycles the achieved instances took (a histogram), the failures
  as red marks at the cycle they stopped.

The row's title gives the folder's name, the count, the success rate and the
instances with collisions, from `pug.sweep.summary` (the same figures as the sweep's
own table).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pug.sweep import MARGIN, cause, summary

GOOD, BAD, EDGE = "#3b6fb6", "#c0392b", "#7f8c8d"


def load(folder: Path) -> list[dict]:
    text = (folder / "results.jsonl").read_text(encoding="utf-8")
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def outcomes(ax, rows: list[dict]) -> None:
    causes = summary(rows)["causes"]  # most frequent first
    clean = sum(1 for r in rows if cause(r) is None)
    labels = ["achieved", *causes]
    counts = [clean, *causes.values()]
    bars = ax.barh(range(len(labels)), counts, color=[GOOD] + [BAD] * len(causes))
    ax.set_yticks(range(len(labels)), [_short(s) for s in labels], fontsize=8)
    ax.invert_yaxis()
    ax.set_xscale("log")  # a handful of failures beside a thousand successes
    ax.set_xlim(0.5, max(counts) * 3)
    touched = [0, *(sum(1 for r in rows if r["collisions"] and cause(r) == c) for c in causes)]
    for bar, label, n, t in zip(bars, labels, counts, touched, strict=True):
        note = f"{n}, {t} with collisions" if t and label != "collision" else str(n)
        ax.text(bar.get_width() * 1.1, bar.get_y() + bar.get_height() / 2, note, va="center", fontsize=8)
    ax.set_xlabel("instances (log scale)")
    ax.set_title("outcomes", fontsize=9)


def clearance(ax, rows: list[dict]) -> None:
    gaps = [r["min_clearance"] for r in rows if r["min_clearance"] is not None]
    ax.set_title("closest approach to an obstacle", fontsize=9)
    ax.set_xlabel("surface to surface")
    if not gaps:
        ax.text(0.5, 0.5, "no obstacles", ha="center", va="center", transform=ax.transAxes, color=EDGE)
        return
    clear = summary(rows)["clearance"]
    ax.hist(gaps, bins=60, color=GOOD)
    ax.set_yscale("log")  # the few close passes beside the many wide ones
    ax.axvline(
        MARGIN, color=BAD, ls="--", lw=1, label=f"margin {MARGIN}: {clear['at_least_margin']}/{len(gaps)} at or above"
    )
    ax.axvline(0.0, color="black", lw=1, label=f"contact (closest {clear['min']:.4f})")
    ax.set_ylabel("instances (log scale)")
    ax.legend(fontsize=7)


def cycles(ax, rows: list[dict]) -> None:
    done = [r["cycles"] for r in rows if r["achieved"]]
    failed = [r["cycles"] for r in rows if not r["achieved"]]
    ax.hist(done, bins=40, color=GOOD, label=f"achieved ({len(done)})")
    if failed:
        ax.plot(failed, [0.5] * len(failed), "v", color=BAD, label=f"not achieved ({len(failed)})")
    ax.set_xlabel("cycles to the goal")
    ax.set_ylabel("instances")
    ax.set_title("cycles", fontsize=9)
    ax.legend(fontsize=7)


def _short(text: str) -> str:
    return text.removeprefix("stuck: ")


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    out, folders = Path(argv[0]), [Path(a) for a in argv[1:]]
    for folder in folders:
        if not (folder / "results.jsonl").is_file():
            print(f"plot_sweep: error: no results.jsonl in {folder}", file=sys.stderr)
            return 2
    fig = Figure(figsize=(15.0, 3.6 * len(folders)), layout="constrained")
    FigureCanvasAgg(fig)
    rows_of = fig.subfigures(len(folders), 1, squeeze=False)[:, 0]
    for folder, sub in zip(folders, rows_of, strict=True):
        rows = load(folder)
        s = summary(rows)
        sub.suptitle(
            f"{folder.name}: {s['instances']} instances, {100.0 * s['rate']:.1f}% achieved, "
            f"{s['with_collisions']} with collisions",
            fontsize=10,
        )
        axes = sub.subplots(1, 3, width_ratios=(1.0, 1.2, 1.2))
        outcomes(axes[0], rows)
        clearance(axes[1], rows)
        cycles(axes[2], rows)
    fig.savefig(out, dpi=110)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
