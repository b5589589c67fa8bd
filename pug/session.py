"""One run of a scenario, as `pug run` and `pug learn` perform it: load knowledge,
build the world, the agent and (unless disabled) the learner, and run the cycle."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pug.agent import Agent, RunResult
from pug.errors import PugError, PugErrors, Span
from pug.events import Bus
from pug.memory import KnowledgeBase
from pug.resources import bundled  # noqa: F401  (re-exported for the CLI and tests)
from pug.syntax import ast
from pug.syntax.loader import Loader
from pug.trace import Trace
from pug.worlds import WORLDS

DEFAULT_SCENARIO = "avoid-obstacles.pug"


@dataclass
class Session:
    kb: KnowledgeBase
    scenario: ast.Scenario
    scenario_file: str
    agent: Agent
    learner: object | None


def load_checked(paths) -> tuple[KnowledgeBase, list[ast.Module]]:
    """Load files (and their includes) into one knowledge base; everything `pug check`
    rejects is rejected here too, before anything runs (PugErrors holds every error)."""
    from pug.check import Checker

    loader = Loader()
    for p in paths:
        loader.load(p)
    if loader.errors:
        raise PugErrors(loader.errors)
    errors = Checker(loader.kb, loader.modules).run()
    if errors:
        raise PugErrors(errors)
    return loader.kb, loader.modules


def world_for(scenario: ast.Scenario, kb: KnowledgeBase, hint: str = ""):
    """The scenario's own :world, built for it; an unknown world is the user's error."""
    if scenario.world not in WORLDS:
        span = scenario.world_span or scenario.span
        raise PugError(
            span,
            f"unknown world '{scenario.world}'; known: {', '.join(WORLDS)}{hint}",
            source=kb.sources.get(span.file) if span else None,
        )
    return WORLDS[scenario.world](scenario, kb)


def load_scenario(
    scenario_path: str | Path, kb_paths=(), scenario_name: str | None = None
) -> tuple[KnowledgeBase, ast.Scenario]:
    """Load the scenario file and extra knowledge, checked. A file holding several
    scenarios needs `scenario_name`."""
    kb, modules = load_checked([scenario_path, *kb_paths])
    own = [m for m in modules if m.file == str(scenario_path)]
    scenarios = [f for m in own for f in m.forms if isinstance(f, ast.Scenario)]
    if not scenarios:
        raise PugError(
            Span(str(scenario_path), 1, 1),
            "this file defines no (scenario ...)",
            source=kb.sources.get(str(scenario_path)),
        )
    return kb, _choose(scenarios, scenario_name, str(scenario_path), kb)


def _choose(scenarios: list[ast.Scenario], name: str | None, file: str, kb: KnowledgeBase) -> ast.Scenario:
    names = [s.name for s in scenarios]
    if name is None:
        if len(scenarios) > 1:
            raise PugError(
                scenarios[1].span,
                f"this file holds {len(scenarios)} scenarios ({', '.join(names)}): choose one with --scenario NAME",
                source=kb.sources.get(file),
            )
        return scenarios[0]
    for s in scenarios:
        if s.name == name:
            return s
    from pug.errors import did_you_mean

    raise PugError(
        Span(file, 1, 1),
        f"no scenario '{name}' in this file; it holds {', '.join(names)}{did_you_mean(name, names)}",
        source=kb.sources.get(file),
    )


def make_session(
    scenario_path,
    kb_paths=(),
    *,
    scenario_name: str | None = None,
    learn: bool = True,
    trace_stream=None,
    max_cycles: int | None = None,
    reporter=None,
    bus: Bus | None = None,
    trace_level: str = "cycles",
) -> Session:
    """`trace_stream` and `reporter` subscribe to the run's event bus (`bus`, or a new one)."""
    kb, scenario = load_scenario(scenario_path, kb_paths, scenario_name)
    world = world_for(scenario, kb)
    bus = bus if bus is not None else Bus()
    if trace_stream is not None:
        Trace(trace_stream, trace_level).subscribe(bus)
    if reporter is not None:
        reporter.subscribe(bus)
    learner = None
    if learn:
        from pug.learn import Learner

        learner = Learner(kb, scenario=scenario.name, trace=bus)  # it publishes on the bus
    options = {"kb": [str(p) for p in kb_paths]}
    agent = Agent(kb, scenario, world, learner=learner, max_cycles=max_cycles, bus=bus, options=options)
    return Session(kb, scenario, str(scenario_path), agent, learner)


def run(session: Session) -> RunResult:
    return session.agent.run()
