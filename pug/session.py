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
    kb_files: list[str]  # loaded files that hold knowledge (Loader.knowledge_files)


def load_scenario(
    scenario_path: str | Path, kb_paths=(), scenario_name: str | None = None
) -> tuple[KnowledgeBase, ast.Scenario, list[str]]:
    """Load the scenario file and extra knowledge; everything `pug check` rejects is
    rejected here too, before anything runs. A file holding several scenarios needs
    `scenario_name`."""
    from pug.check import Checker

    loader = Loader()
    loader.load(scenario_path)
    for p in kb_paths:
        loader.load(p)
    if loader.errors:
        raise PugErrors(loader.errors)
    kb = loader.kb
    errors = Checker(kb, loader.modules).run()
    if errors:
        raise PugErrors(errors)
    own = [m for m in loader.modules if m.file == str(scenario_path)]
    scenarios = [f for m in own for f in m.forms if isinstance(f, ast.Scenario)]
    if not scenarios:
        raise PugError(
            Span(str(scenario_path), 1, 1),
            "this file defines no (scenario ...)",
            source=kb.sources.get(str(scenario_path)),
        )
    scenario = _choose(scenarios, scenario_name, str(scenario_path), kb)
    if scenario.world not in WORLDS:
        raise PugError(
            scenario.span,
            f"unknown world '{scenario.world}'; known: {', '.join(WORLDS)}",
            source=kb.sources.get(scenario.span.file) if scenario.span else None,
        )
    return kb, scenario, loader.knowledge_files()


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
    kb, scenario, kb_files = load_scenario(scenario_path, kb_paths, scenario_name)
    world = WORLDS[scenario.world](scenario, kb)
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
    return Session(kb, scenario, str(scenario_path), agent, learner, kb_files)


def run(session: Session) -> RunResult:
    return session.agent.run()
