"""Make the trajectory figures of docs/learning.md (the paper's Figure 1 (a)-(c)).

Runs the three bundled scenarios of §5 -- approach, turn-and-approach and
avoid-obstacles -- each starting with no skills and learning from scratch, through
the public Python API, and writes into docs/figures/:

  * NAME.png           the run drawn by pug.plot.plot_run (as `pug run --plot`);
  * NAME.learned.pug   everything learned, as pug.learn.learned_source writes it
                       (as `pug learn -o`), its include relative to docs/figures.

Run from anywhere (paths are taken from this file's place in the repository):

    python scripts/make_figures.py

Nothing in a run depends on time or randomness, so two runs write identical files.
Exit status 0 when every scenario achieves its goal, 1 otherwise.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from pug.learn import learned_source
from pug.plot import plot_run
from pug.session import make_session

REPO = Path(__file__).resolve().parent.parent
SCENARIOS = ("approach", "turn-and-approach", "avoid-obstacles")
OUT = Path("docs") / "figures"


def make(name: str) -> bool:
    # paths relative to the repository root, so the learned files' provenance lines
    # and includes do not name this machine's directories
    scenario = Path("scenarios") / f"{name}.pug"
    session = make_session(str(scenario), learn=True)
    result = session.agent.run()
    plot_run(session, OUT / f"{name}.png", None)
    learned = OUT / f"{name}.learned.pug"
    learned.write_text(learned_source(session, learned), encoding="utf-8")
    status = "achieved" if result.achieved else f"NOT achieved ({result.reason})"
    print(
        f"{name}: {status} in {result.cycles} cycles, {result.collisions} collisions; "
        f"learned {len(result.learned_skills)} skills, {len(result.learned_concepts)} concepts"
    )
    for skill in result.learned_skills:
        print(f"    skill   {skill}")
    for concept in result.learned_concepts:
        print(f"    concept {concept}")
    print(f"    wrote {OUT / (name + '.png')} and {learned}")
    return result.achieved


def main() -> int:
    os.chdir(REPO)
    OUT.mkdir(parents=True, exist_ok=True)
    results = [make(name) for name in SCENARIOS]
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main())
