"""The public Python API (CONTRACT §7, docs/api.md): load knowledge, build an agent for
a scenario in its own world or in a world written in Python, step it or run it.

    kb = pug.load("drone.pug")
    agent = pug.Agent(kb, scenario="climb", world=MyWorld())
    record = agent.step()        # one decision cycle
    result = agent.run()         # to the end of the run

Every mistake a user can make raises `pug.PugError` (with a position when it lies in a
.pug text). A user's world is wrapped in `_UserWorld`, which checks what it returns and
supplies what the decision cycle needs beyond the `pug.World` protocol.
"""

from __future__ import annotations

import numbers
from pathlib import Path

from pug.agent import Agent as _Agent
from pug.agent import CycleRecord, RunResult
from pug.errors import PugError, Span
from pug.events import Bus
from pug.memory import KnowledgeBase
from pug.session import load_checked, world_for
from pug.syntax import ast
from pug.trace import Trace
from pug.worlds.base import WorldEvent

__all__ = ["load", "Agent", "CycleRecord", "RunResult", "KnowledgeBase"]


def load(*paths: str | Path) -> KnowledgeBase:
    """Load .pug files (knowledge and scenarios) into one knowledge base, following
    includes, and check it as `pug check` does. Raises PugError (a PugErrors holding
    every error found)."""
    if not paths:
        raise PugError(None, "pug.load needs at least one .pug file")
    return load_checked(paths)[0]


def _readable(exc: PugError, kb) -> PugError:
    """A fault with the text it points into (a learned form's own printed text too)."""
    from pug.learn.output import locate_fault

    return locate_fault(exc, kb)


class Agent:
    """A PUG/L agent pursuing one scenario's goals in a world.

    kb        a knowledge base from `pug.load`. Learning adds to it, so a second agent
              built on the same kb starts with what the first one learned (load again
              for a fresh start).
    scenario  a scenario's name in kb, or None when kb holds exactly one (or a
              scenario itself, such as a family's instance).
    world     an object implementing `pug.World`, or None for the scenario's own
              :world (rover2d, process). With a world of your own, the scenario gives
              the goals, :max-cycles and :threshold; its :entities are not used.
    learn     learn skills and affordance concepts at retrieval failures (paper §4).
    max_cycles  overrides the scenario's :max-cycles.
    trace     a text stream to write the CONTRACT §5 trace to (JSON lines), at
              `trace_level` (cycles, plans or simulation, as pug run --trace-level).
    """

    def __init__(
        self,
        kb: KnowledgeBase,
        scenario: str | None = None,
        world=None,
        learn: bool = True,
        *,
        max_cycles: int | None = None,
        trace=None,
        trace_level: str = "cycles",
    ) -> None:
        if not isinstance(kb, KnowledgeBase):
            raise PugError(None, f"pug.Agent needs a knowledge base from pug.load(...), not {type(kb).__name__}")
        self.kb = kb
        self.scenario: ast.Scenario = _pick_scenario(kb, scenario)
        if world is None:
            self.world = world_for(self.scenario, kb, hint=" (or pass world=...)")
            inner = self.world
        else:
            self.world = world
            inner = _UserWorld(world)
        if max_cycles is not None and (not isinstance(max_cycles, int) or max_cycles < 1):
            raise PugError(None, f"max_cycles must be a positive integer, not {max_cycles!r}")
        self._inner_world = inner
        self._bus = Bus()
        if trace is not None:
            Trace(trace, trace_level).subscribe(self._bus)
        self._learn = learn
        self._max_cycles = max_cycles
        # for the trace header: the world, when it is the user's
        self._options = {} if world is None else {"world": f"python:{type(world).__name__}"}
        self.episode = 1
        self._start()

    def _start(self) -> None:
        """A run from cycle 0. Each episode has its own learner (what it remembers of
        failed attempts is by cycle number); what was learned stays in kb."""
        learner = None
        if self._learn:
            from pug.learn import Learner  # sympy and the learner only when learning

            learner = Learner(self.kb, scenario=self.scenario.name, trace=self._bus)  # it publishes on the bus
        self._agent = _Agent(
            self.kb,
            self.scenario,
            self._inner_world,
            learner=learner,
            max_cycles=self._max_cycles,
            bus=self._bus,
            options=self._options,
        )

    def subscribe(self, handler, kinds=None) -> None:
        """Call handler(record) for each event of the run, as the trace has them
        (CONTRACT §5: "cycle", "learned", "intention-started", ...); `kinds` picks some."""
        self._bus.subscribe(handler, kinds)

    def reset(self) -> None:
        """Start a new episode: the world's reset(), then a fresh run from cycle 0 that
        keeps everything learned so far (in kb)."""
        self._inner_world.reset()
        self.episode += 1
        self._start()

    def step(self) -> CycleRecord:
        """One decision cycle: .cycle, .beliefs {text: veracity}, .intentions [text],
        .controls {(entity id, attribute): value}; .done on the cycle that ends the run."""
        if self._agent.result is not None:
            raise PugError(None, f"the run is over ({self._agent.result.reason}); agent.reset() starts another episode")
        try:
            return self._agent.step()
        except PugError as exc:
            raise _readable(exc, self._agent.kb) from None

    def run(self) -> RunResult:
        """Step to the end of the run: .achieved, .cycles, .reason, .learned_skills,
        .learned_concepts (and .collisions, .fuel, .goals, .failures)."""
        try:
            return self._agent.run()
        except PugError as exc:
            raise _readable(exc, self._agent.kb) from None

    @property
    def cycle(self) -> int:
        """The number of the last cycle stepped (0 before and on the first)."""
        return self._agent.cycle

    @property
    def result(self) -> RunResult | None:
        """The run's result once it has ended, else None."""
        return self._agent.result

    @property
    def done(self) -> bool:
        return self._agent.result is not None

    @property
    def scenario_file(self) -> str:
        return self.scenario.span.file if self.scenario.span else "?"

    def learned_source(self) -> str:
        """Everything learned so far, as .pug source: what `pug learn` prints, includes
        of the loaded knowledge files (relative to the current directory) first, so the
        text checks and runs on its own."""
        from pug.learn import learned_source

        return learned_source(self, None)


def _pick_scenario(kb: KnowledgeBase, name: str | ast.Scenario | None) -> ast.Scenario:
    if isinstance(name, ast.Scenario):
        return name  # e.g. a family's instance (pug.gym.ScenarioEnv(family).scenario)
    if name is not None:
        if name in kb.scenarios:
            return kb.scenarios[name]
        from pug.errors import did_you_mean

        known = ", ".join(kb.scenarios) or "none"
        raise PugError(
            None, f"no scenario '{name}' in the loaded files{did_you_mean(name, kb.scenarios)}; known: {known}"
        )
    if len(kb.scenarios) == 1:
        return next(iter(kb.scenarios.values()))
    if not kb.scenarios:
        raise PugError(Span(kb.files[0], 1, 1) if kb.files else None, "the loaded files define no (scenario ...)")
    raise PugError(
        None, f"the loaded files define several scenarios ({', '.join(kb.scenarios)}); name one: scenario=..."
    )


class _UserWorld:
    """A user's `pug.World` as the decision cycle uses it: percepts checked and their
    numbers made plain floats, step() events optional, truth() and out_of_fuel()
    supplied when the world has none."""

    def __init__(self, world) -> None:
        for method in ("perceive", "act", "step"):
            if not callable(getattr(world, method, None)):
                raise PugError(None, f"the world {type(world).__name__} has no {method}() method (see pug.World)")
        self.world = world
        self.name = type(world).__name__
        self._last: dict = {}

    def reset(self) -> None:
        reset = getattr(self.world, "reset", None)
        if not callable(reset):
            raise PugError(None, f"the world {self.name} has no reset() method: it cannot start a new episode")
        reset()
        self._last = {}

    def perceive(self):
        percepts = self.world.perceive()
        if not isinstance(percepts, dict):
            raise PugError(
                None,
                f"{self.name}.perceive() must return {{type: [{{'id': ..., attr: value}}]}}, not {type(percepts).__name__}",
            )
        out: dict[str, list[dict]] = {}
        for etype, rows in percepts.items():
            if not isinstance(etype, str) or not isinstance(rows, (list, tuple)):
                raise PugError(
                    None, f"{self.name}.perceive(): each entry must be type name -> list of entities ({etype!r})"
                )
            kept = []
            for row in rows:
                if not isinstance(row, dict) or "id" not in row:
                    raise PugError(
                        None, f"{self.name}.perceive(): every {etype} entity must be a dict with an 'id' ({row!r})"
                    )
                kept.append({str(k): _plain(v) for k, v in row.items()})
            out[etype] = kept
        self._last = out
        return out

    def act(self, controls) -> None:
        self.world.act(dict(controls))

    def step(self) -> list[WorldEvent]:
        events = self.world.step()
        return [e for e in events if isinstance(e, WorldEvent)] if events else []

    def truth(self) -> dict:
        truth = getattr(self.world, "truth", None)
        found = truth() if callable(truth) else None
        if found is not None:
            return found
        # no ground truth of its own: what the agent last perceived
        return {row["id"]: {k: v for k, v in row.items() if k != "id"} for rows in self._last.values() for row in rows}

    def out_of_fuel(self) -> bool:
        check = getattr(self.world, "out_of_fuel", None)
        return bool(check()) if callable(check) else False

    @property
    def stop_reason(self) -> str:
        return str(getattr(self.world, "stop_reason", "out of fuel"))


def _plain(v):
    """numpy scalars and other Real numbers as Python floats (JSON, speed); the rest as is."""
    if isinstance(v, (bool, int, float, str)):
        return v
    if isinstance(v, numbers.Real):
        return float(v)
    if isinstance(v, list):
        return tuple(v)
    return v
