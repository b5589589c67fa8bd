"""Console output for runs (rich): the story as it happens, a summary table at the end.
Nothing here changes what the agent does: the reporter subscribes to the run's event
bus (pug.events) and prints records.

Watch levels, as in Soar's `watch`:
  (default)  the story: retrieval failures, learning, intentions started and stopped,
             collisions, controls that cancel, and why the run stopped;
  -v         also one line a cycle: the intentions and the controls;
  -vv        also the beliefs whose veracity or utility changed, and each cycle's plan
             (the task plan's AND tree, the motion-plan candidates and the chosen set).
`--quiet` prints nothing but errors.

When stdout is not a terminal the console is WIDTH columns wide, so tables keep
long learned names on one line instead of folding them mid-word.
"""

from __future__ import annotations

import re
import sys

from rich.console import Console
from rich.table import Table
from rich.text import Text

from pug.events import PLAN, Bus
from pug.explain import candidate_lines, story, tree_lines

CHANGE = 1e-3  # a belief's veracity must move this much to be shown as changed (-vv)
FLICKER = 10  # cycles: a restart this soon after a stop is not re-announced
WIDTH = 120  # columns when stdout is not a terminal
_NUMBER = re.compile(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?")
STORY = (
    "retrieval-failure",
    "learned",
    "learning-failure",
    "intention-started",
    "intention-stopped",
    "collision",
    "cancel",
    "stop",
)


def make_console(file=None) -> Console:
    file = file or sys.stdout
    tty = hasattr(file, "isatty") and file.isatty()
    return Console(file=file, highlight=False, soft_wrap=True, width=None if tty else WIDTH)


class Reporter:
    def __init__(self, *, quiet: bool = False, verbose: int | bool = 0, console: Console | None = None) -> None:
        self.quiet = quiet
        self.verbose = 0 if quiet else int(verbose)
        self.console = console or make_console()
        self._last: dict[str, tuple[float, float]] = {}
        self._stopped_at: dict[str, int] = {}  # intention text -> cycle it last stopped
        self._flickering: set[str] = set()  # restarted too soon to be announced
        self._plan_shape: list[str] = []  # -vv prints a plan again only when its shape changes

    def subscribe(self, bus: Bus) -> None:
        if self.quiet:
            return
        kinds = list(STORY)
        if self.verbose >= 1:
            kinds.append("cycle")
        if self.verbose >= 2:
            kinds.append(PLAN)
        bus.subscribe(self, kinds)

    def __call__(self, record: dict) -> None:
        handler = getattr(self, "_on_" + record["type"].replace("-", "_"))
        handler(record)

    def say(self, text: str) -> None:
        if not self.quiet:
            self.console.print(text, markup=False, highlight=False)

    def _event(self, cycle: int, *parts: tuple[str, str] | str) -> None:
        if self.quiet:
            return
        self.console.print(Text.assemble((f"cycle {cycle:>4}  ", "dim"), *parts))

    # ------------------------------------------------------------ the story (§5.5)
    def _tell(self, r: dict) -> None:
        told = story(r)
        if told is not None:
            (label, style), rest = told
            self._event(r["cycle"], (label, style), rest)

    _on_retrieval_failure = _on_learned = _on_learning_failure = _on_collision = _on_cancel = _tell

    def _on_intention_started(self, r: dict) -> None:
        text, cycle = r["intention"], r["cycle"]
        stopped = self._stopped_at.get(text)
        if stopped is not None and cycle - stopped <= FLICKER and not self.verbose:
            # an intention hovering at its target's threshold stops and restarts every
            # few cycles; the trace has every event, the story only the first and last
            self._flickering.add(text)
            return
        self._flickering.discard(text)
        self._tell(r)

    def _on_intention_stopped(self, r: dict) -> None:
        text = r["intention"]
        self._stopped_at[text] = r["cycle"]
        if text not in self._flickering:
            self._tell(r)

    def _on_stop(self, r: dict) -> None:
        if not r["achieved"]:
            self._tell(r)

    # ------------------------------------------------------------ -v and -vv
    def _on_cycle(self, r: dict) -> None:
        if r.get("ended"):
            return  # the run ends here, before planning: the stop line says why
        self.say(self.cycle_line(r))
        if self.verbose >= 2:
            changed = self.changed_beliefs(r)
            if changed:
                self.say("            beliefs " + " ".join(changed))

    def cycle_line(self, r: dict) -> str:
        acts = " ".join(r["intentions"]) or "-"
        ctl = (
            " ".join(f"{ident}^{attr}={v:+.4g}" for ident, attrs in r["controls"].items() for attr, v in attrs.items())
            or "-"
        )
        return f"cycle {r['cycle']:>4}  intentions {acts} | controls {ctl}"

    def changed_beliefs(self, r: dict) -> list[str]:
        out = []
        for b in r["beliefs"]:
            key, v, u = b["belief"], b["veracity"], b.get("utility", 0.0)
            old = self._last.get(key)
            if old is None or abs(old[0] - v) > CHANGE or abs(old[1] - u) > CHANGE:
                out.append(f"{key}={v:.3f}" + (f" u={u:+.3g}" if u else ""))
            self._last[key] = (v, u)
        return out

    def _on_plan(self, r: dict) -> None:
        lines = tree_lines(r["tree"], r["threshold"]) + tree_lines(r["maintenance"], r["threshold"])
        lines += candidate_lines(r)
        shape = [_NUMBER.sub("#", line) for line in lines]  # the plan without its numbers
        if shape == self._plan_shape:
            self.say("            plan as before")
            return
        self._plan_shape = shape
        for line in lines:
            self.say("            " + line)

    # ------------------------------------------------------------ after the run
    def summary(self, session, result) -> None:
        if self.quiet:
            return
        self.console.print(summary_table(session, result))


def _beside(v: float, threshold: float | None) -> str:
    """v to 3 places, or as many more as it takes to read on the right side of the
    threshold (0.7999 short of 0.8 must not print as 0.800)."""
    places = 3
    while threshold is not None and places < 12 and (float(f"{v:.{places}f}") >= threshold) != (v >= threshold):
        places += 1
    return f"{v:.{places}f}"


def summary_table(session, result) -> Table:
    """Goals with their final veracities beside the threshold, then cycles, fuel,
    collisions (in worlds that have them), intentions, learning."""
    scenario = session.scenario
    agent = getattr(session, "agent", None)
    threshold = getattr(agent, "threshold", None)
    outcome = "achieved" if result.achieved else f"not achieved: {result.reason}"
    table = Table(
        title=f"scenario {scenario.name} ({scenario.world}) — {outcome}", title_justify="left", show_header=False
    )
    table.add_column("", style="bold", no_wrap=True)
    table.add_column("value", overflow="fold")
    table.add_column("", justify="right", no_wrap=True)
    for text, v in result.goals:
        ok = threshold is not None and v >= threshold
        against = f" {'≥' if ok else '<'} {threshold:g}" if threshold is not None else ""
        table.add_row(
            "goal", text, Text(f"{_beside(v, threshold)}{against} {'✓' if ok else '✗'}", style="green" if ok else "red")
        )
    table.add_section()
    limit = getattr(agent, "max_cycles", None)
    table.add_row("cycles", str(result.cycles), f"of {limit}" if limit else "")
    if result.fuel is not None:
        start = _start_fuel(scenario)
        used = f"used {start - result.fuel:.2f}" if start is not None else ""
        table.add_row("fuel left", f"{result.fuel:.2f}", used)
    if result.collisions or getattr(getattr(agent, "world", None), "can_collide", True):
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
