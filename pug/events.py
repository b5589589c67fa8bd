"""One event bus for a run: the agent, the learner and the world's events are published
here once, as plain records (the trace's JSON objects, CONTRACT §5), and every consumer
— the trace file, the console story, a plot's history, a sweep's measurements —
subscribes to the kinds it wants.

Publishers ask `wants(kind)` before building an expensive record (a cycle's beliefs,
a plan tree, simulated trajectories), so what a run records costs nothing unless
someone listens: a sweep with no trace builds no cycle records at all.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

Record = dict  # {"type": kind, field: value, ...}: JSON-able data only
Handler = Callable[[Record], None]

# kinds whose records are costly, published only at trace level `plans` / `simulation`
PLAN, SIMULATION = "plan", "simulation"
PERCEIVE = "perceive"  # {cycle}: published before each perception, for live observers; never traced


@dataclass(frozen=True, slots=True)
class _Subscription:
    handler: Handler
    kinds: frozenset[str] | None  # None: every kind not excluded
    exclude: frozenset[str]

    def accepts(self, kind: str) -> bool:
        if kind in self.exclude:
            return False
        return self.kinds is None or kind in self.kinds


class Bus:
    def __init__(self) -> None:
        self._subscriptions: list[_Subscription] = []
        self._wanted: dict[str, tuple[Handler, ...]] = {}  # kind -> handlers, cached

    def subscribe(self, handler: Handler, kinds: Iterable[str] | None = None, *, exclude: Iterable[str] = ()) -> None:
        """Call `handler(record)` for each published record of `kinds` (all when None)
        except those in `exclude`."""
        self._subscriptions.append(
            _Subscription(handler, None if kinds is None else frozenset(kinds), frozenset(exclude))
        )
        self._wanted.clear()

    def _handlers(self, kind: str) -> tuple[Handler, ...]:
        found = self._wanted.get(kind)
        if found is None:
            found = self._wanted[kind] = tuple(s.handler for s in self._subscriptions if s.accepts(kind))
        return found

    def wants(self, kind: str) -> bool:
        return bool(self._handlers(kind))

    def emit(self, kind: str, /, **fields) -> None:
        handlers = self._handlers(kind)
        if not handlers:
            return
        record = {"type": kind, **fields}
        for handler in handlers:
            handler(record)


class Recorder:
    """Keeps the records it is given, in order (e.g. for a plot drawn after the run).
    `drop` names fields not kept, such as a cycle's beliefs."""

    def __init__(self, drop: Iterable[str] = ()) -> None:
        self.records: list[Record] = []
        self._drop = frozenset(drop)

    def __call__(self, record: Record) -> None:
        if self._drop:
            record = {k: v for k, v in record.items() if k not in self._drop}
        self.records.append(record)
