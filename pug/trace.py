"""The run trace (CONTRACT §5, docs/trace.md): one JSON object a line, written as the
run goes, by a subscriber of the run's event bus (pug.events).

Levels: `cycles` writes every record but the costly ones; `plans` adds a `plan`
record a cycle (the task plan's AND tree with affordances and why each intention runs
or waits, and the motion-plan candidates with their simulated utilities and the chosen
set); `simulation` adds a `simulation` record a cycle (every candidate's simulated
states). A trace whose name ends in `.gz` is written and read gzip-compressed.

The plan tree's record is built here from the task planner's nodes (duck-typed: any
object with the GoalNode fields), so the agent and the viewer share one layout.
"""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path
from typing import IO

from pug.errors import PugError
from pug.events import PERCEIVE, PLAN, SIMULATION, Bus

LEVELS = ("cycles", "plans", "simulation")
_EXCLUDED = {"cycles": (PERCEIVE, PLAN, SIMULATION), "plans": (PERCEIVE, SIMULATION), "simulation": (PERCEIVE,)}


class Trace:
    """Writes the records it is given as JSON lines to `stream` (None: writes nothing)."""

    def __init__(self, stream: IO[str] | None, level: str = "cycles") -> None:
        if level not in LEVELS:
            raise PugError(None, f"unknown trace level '{level}'; known: {', '.join(LEVELS)}")
        self.stream = stream
        self.level = level
        self._owned = False

    @classmethod
    def open(cls, path, level: str = "cycles") -> Trace:
        """A trace written to `path` (gzip when it ends in .gz); close() when done."""
        path = Path(path)
        try:
            if path.suffix == ".gz":
                stream = gzip.open(path, "wt", encoding="utf-8")
            else:
                stream = open(path, "w", encoding="utf-8")  # noqa: SIM115
        except OSError as exc:
            raise PugError(None, f"cannot write trace {path}: {exc.strerror or exc}") from None
        trace = cls(stream, level)
        trace._owned = True
        return trace

    def subscribe(self, bus: Bus) -> None:
        if self.stream is not None:
            bus.subscribe(self, exclude=_EXCLUDED[self.level])

    def __call__(self, record: dict) -> None:
        if record["type"] == "header":
            record = {**record, "trace_level": self.level}
        self._write(record)

    def emit(self, record_type: str, /, **fields) -> None:
        self._write({"type": record_type, **fields})

    def _write(self, record: dict) -> None:
        if self.stream is not None:
            self.stream.write(json.dumps(record, sort_keys=False, default=_plain, allow_nan=False) + "\n")

    def close(self) -> None:
        if self._owned and self.stream is not None:
            self.stream.close()
            self.stream = None


def _plain(value: object) -> object:
    if isinstance(value, (set, frozenset, tuple)):
        return list(value)
    return str(value)


def finite(x: float) -> float | None:
    """JSON has no infinities or NaN: those become null."""
    return x if math.isfinite(x) else None


# ---------------------------------------------------------------- reading


# fields that `pug explain` and `pug view` read from every record of a type (a subset of
# CONTRACT §5's): a record without them is refused in one line instead of a KeyError
REQUIRED: dict[str, tuple[str, ...]] = {
    "cycle": ("cycle", "entities"),
    "plan": ("cycle",),
    "simulation": ("cycle",),
    "retrieval-failure": ("cycle", "goal"),
    "learned": ("cycle", "goal"),
    "intention-started": ("cycle", "intention", "reason"),
    "intention-stopped": ("cycle", "intention", "reason"),
    "collision": ("cycle", "entities"),
    "side": ("cycle", "text"),
}


def read_records(path) -> list[dict]:
    """Every record of a trace file (plain or gzip), in order; a user error (one plain
    line naming the file) when it cannot be read or is not JSON lines."""
    path = Path(path)
    try:
        with path.open("rb") as raw:
            compressed = raw.read(2) == b"\x1f\x8b"
        opener = gzip.open if compressed else open
        with opener(path, "rt", encoding="utf-8") as stream:
            out = []
            for n, line in enumerate(stream, 1):
                line = line.strip()
                if not line:
                    continue
                try:
                    record = json.loads(line)
                except json.JSONDecodeError as exc:
                    raise PugError(None, f"trace {path}: line {n} is not JSON: {exc.msg}") from None
                if not isinstance(record, dict) or "type" not in record:
                    raise PugError(None, f'trace {path}: line {n} is not a trace record (no "type")')
                missing = [f for f in REQUIRED.get(record["type"], ()) if f not in record]
                if missing:
                    raise PugError(
                        None, f"trace {path}: line {n}, a {record['type']} record, lacks {', '.join(missing)}"
                    )
                out.append(record)
    except OSError as exc:
        raise PugError(None, f"cannot read trace {path}: {exc.strerror or exc}") from None
    except (EOFError, gzip.BadGzipFile, UnicodeDecodeError) as exc:
        raise PugError(None, f"cannot read trace {path}: {exc}") from None
    return out


# ---------------------------------------------------------------- plan records


def why(affordance: float, executing: bool, chosen: bool, full: float) -> str:
    """Why an intention of the task plan runs or waits (§3.3)."""
    if not executing:
        if affordance <= 0.0:
            return "waits: affordance 0, so its conditions became subgoals (§3.3, first principle)"
        return "waits: another skill for this goal acts on the same controls with a higher affordance"
    if affordance <= 0.0:
        return "waits: affordance 0 now, so it does not execute (§3.3)"
    if not chosen:
        return "waits: motion planning left it out of the chosen set"
    if affordance < full:
        return (
            f"runs: affordance {affordance:.3f} is between 0 and 1, so it executes while its conditions' "
            "skills raise it (§3.3, second principle)"
        )
    if affordance < 1.0:
        return f"runs: affordance {affordance:.3f} ≥ {full:g} counts as full"
    return "runs: affordance 1"


def tree_record(node, chosen: set, full: float, now=None) -> dict:
    """A task-plan GoalNode as plain data: goal, veracity, options with their affordances,
    run/wait state and the reason, and subgoals. `now` = (state, affordance function)
    re-values a tree built on an earlier cycle (the motion planner's maintenance goals)."""
    veracity = node.goal.veracity(now[0]) if now else node.veracity
    out = {"goal": node.goal.text(), "veracity": veracity}
    if node.retrieval_failed:
        out["retrieval_failed"] = True
    options = []
    for opt in node.options:
        a = now[1](opt.intention) if now else opt.affordance
        runs = opt.executing and a > 0.0 and opt.intention in chosen
        options.append(
            {
                "intention": opt.intention.text(),
                "affordance": a,
                "state": "run" if runs else "wait",
                "why": why(a, opt.executing, opt.intention in chosen, full),
                "subgoals": [tree_record(s, chosen, full, now) for s in opt.subgoals],
            }
        )
    if options:
        out["options"] = options
    return out
