"""Console output for runs (rich): the learning story as it happens, a summary table at
the end, and with -v one line a cycle. Nothing here changes what the agent does."""

from __future__ import annotations

import sys

from rich.console import Console
from rich.table import Table


class Reporter:
    def __init__(self, *, quiet: bool = False, verbose: bool = False, console: Console | None = None) -> None:
        self.quiet = quiet
        self.verbose = verbose
        self.console = console or Console(file=sys.stdout, highlight=False, soft_wrap=True)
        self._last: dict[str, float] = {}

    def say(self, text: str) -> None:
        if not self.quiet:
            self.console.print(text, markup=False)

    # learning story (§5.5)
    def retrieval_failure(self, cycle: int, goal, where: str) -> None:
        self.say(f"cycle {cycle}: no skill for {goal.text()} ({where})")

    def learned(self, cycle: int, kind: str, name: str, goal, why: str = "") -> None:
        self.say(f"cycle {cycle}: learned {kind} {name} for {goal.text()}{' — ' + why if why else ''}")

    def learning_failed(self, cycle: int, message: str) -> None:
        self.say(f"cycle {cycle}: cannot learn: {message}")

    def intention_started(self, cycle: int, intention, reason: str) -> None:
        self.say(f"cycle {cycle}: start {intention.text()} ({reason})")

    def intention_stopped(self, cycle: int, text: str, reason: str) -> None:
        self.say(f"cycle {cycle}: stop {text} ({reason})")

    def cycle(self, cycle: int, state, intentions, controls) -> None:
        if not self.verbose or self.quiet:
            return
        changed = []
        for b in state.all():
            key = b.text()
            if abs(self._last.get(key, -1.0) - b.veracity) > 1e-3:
                changed.append(f"{key}={b.veracity:.2f}")
            self._last[key] = b.veracity
        ctl = " ".join(f"{ident}.{attr}={v:+.3f}" for (ident, attr), v in sorted(controls.items(), key=str))
        self.say(f"[{cycle}] {' '.join(i.text() for i in intentions) or '-'} | {ctl or '-'} | "
                 f"{' '.join(changed)}")

    def summary(self, session, result) -> None:
        if self.quiet:
            return
        table = Table(title=f"scenario {session.scenario.name}", show_header=True)
        table.add_column("what")
        table.add_column("value")
        for text, v in result.goals:
            table.add_row(f"goal {text}", f"{v:.3f}")
        table.add_row("achieved", "yes" if result.achieved else f"no ({result.reason})")
        table.add_row("cycles", str(result.cycles))
        if result.fuel is not None:
            table.add_row("fuel left", f"{result.fuel:.2f}")
        table.add_row("collisions", str(result.collisions))
        table.add_row("intentions used", ", ".join(result.intentions_used) or "-")
        if session.learner is not None:
            table.add_row("learned skills", ", ".join(result.learned_skills) or "-")
            table.add_row("learned concepts", ", ".join(result.learned_concepts) or "-")
        self.console.print(table)
