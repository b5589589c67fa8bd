"""Console output for runs (rich): the learning story as it happens, a summary table at
the end, and with -v one line a cycle. Nothing here changes what the agent does.

The agent and the learner call: `retrieval_failure`, `learned`, `learning_failed`,
`intention_started`, `intention_stopped`, `cycle` (every cycle; prints only with -v),
`summary` (once, after the run) and `say` (free text). `--quiet` silences all of them.
"""

from __future__ import annotations

import sys

from rich.console import Console
from rich.table import Table
from rich.text import Text

CHANGE = 1e-3  # a belief's veracity must move this much to be shown as changed (-v)


FLICKER = 10  # cycles: a restart this soon after a stop is not re-announced


class Reporter:
    def __init__(self, *, quiet: bool = False, verbose: bool = False, console: Console | None = None) -> None:
        self.quiet = quiet
        self.verbose = verbose and not quiet
        self.console = console or Console(file=sys.stdout, highlight=False, soft_wrap=True)
        self._last: dict[str, float] = {}
        self._stopped_at: dict[str, int] = {}  # intention text -> cycle it last stopped
        self._flickering: set[str] = set()  # restarted too soon to be announced

    def say(self, text: str) -> None:
        if not self.quiet:
            self.console.print(text, markup=False, highlight=False)

    def _event(self, cycle: int, *parts: tuple[str, str] | str) -> None:
        if self.quiet:
            return
        self.console.print(Text.assemble((f"cycle {cycle:>4}  ", "dim"), *parts))

    # ------------------------------------------------------------ learning story (§5.5)
    def retrieval_failure(self, cycle: int, goal, where: str) -> None:
        self._event(cycle, ("no skill", "yellow"), f" for {goal.text()} ({where})")

    def learned(self, cycle: int, kind: str, name: str, goal, why: str = "") -> None:
        self._event(cycle, (f"learned {kind}", "bold green"), f" {name} for {goal.text()}", f" — {why}" if why else "")

    def learning_failed(self, cycle: int, message: str) -> None:
        self._event(cycle, ("cannot learn", "bold red"), f": {message}")

    def intention_started(self, cycle: int, intention, reason: str) -> None:
        text = intention.text()
        stopped = self._stopped_at.get(text)
        if stopped is not None and cycle - stopped <= FLICKER and not self.verbose:
            # an intention hovering at its target's threshold stops and restarts every
            # few cycles; the trace has every event, the story only the first and last
            self._flickering.add(text)
            return
        self._flickering.discard(text)
        self._event(cycle, ("start", "cyan"), f" {text} ({reason})")

    def intention_stopped(self, cycle: int, text: str, reason: str) -> None:
        self._stopped_at[text] = cycle
        if text in self._flickering:
            return
        self._event(cycle, ("stop", "magenta"), f" {text} ({reason})")

    # ------------------------------------------------------------ -v: one line a cycle
    def cycle(self, cycle: int, state, intentions, controls) -> None:
        """With -v: the intentions, the controls, and the beliefs whose veracity changed."""
        if not self.verbose:
            return
        self.say(self.cycle_line(cycle, state, intentions, controls))

    def cycle_line(self, cycle: int, state, intentions, controls) -> str:
        changed = []
        for b in state.all():
            key = b.text()
            old = self._last.get(key)
            if old is None or abs(old - b.veracity) > CHANGE:
                changed.append(f"{key}={b.veracity:.3f}")
            self._last[key] = b.veracity
        acts = " ".join(i.text() for i in intentions) or "-"
        ctl = " ".join(f"{ident}^{attr}={v:+.4g}" for (ident, attr), v in sorted(controls.items(), key=str)) or "-"
        return f"cycle {cycle:>4}  intentions {acts} | controls {ctl} | changed {' '.join(changed) or '-'}"

    # ------------------------------------------------------------ after the run
    def summary(self, session, result) -> None:
        if self.quiet:
            return
        self.console.print(summary_table(session, result))


def summary_table(session, result) -> Table:
    """Goals with their final veracities, then cycles, fuel, collisions, intentions, learning."""
    scenario = session.scenario
    threshold = getattr(session.agent, "threshold", None)
    outcome = "achieved" if result.achieved else f"not achieved: {result.reason}"
    table = Table(
        title=f"scenario {scenario.name} ({scenario.world}) — {outcome}", title_justify="left", show_header=False
    )
    table.add_column("", style="bold")
    table.add_column("value", overflow="fold")
    table.add_column("", justify="right")
    for text, v in result.goals:
        ok = threshold is not None and v >= threshold
        table.add_row("goal", text, Text(f"{v:.3f} {'✓' if ok else '✗'}", style="green" if ok else "red"))
    table.add_section()
    limit = getattr(session.agent, "max_cycles", None)
    table.add_row("cycles", str(result.cycles), f"of {limit}" if limit else "")
    if result.fuel is not None:
        start = _start_fuel(scenario)
        used = f"used {start - result.fuel:.2f}" if start is not None else ""
        table.add_row("fuel left", f"{result.fuel:.2f}", used)
    table.add_row("collisions", str(result.collisions), "", style="red" if result.collisions else None)
    table.add_row("intentions used", "\n".join(result.intentions_used) or "-", str(len(result.intentions_used)))
    if session.learner is not None:
        table.add_section()
        table.add_row("learned skills", "\n".join(result.learned_skills) or "-", str(len(result.learned_skills)))
        table.add_row("learned concepts", "\n".join(result.learned_concepts) or "-", str(len(result.learned_concepts)))
        failures = getattr(result, "failures", None)
        if failures:
            table.add_row("learning failures", str(len(failures)), "", style="yellow")
    return table


def _start_fuel(scenario) -> float | None:
    for pattern in scenario.entities:
        for slot in pattern.slots:
            if slot.attr == "fuel" and isinstance(getattr(slot.value, "value", None), (int, float)):
                return float(slot.value.value)
    return None
