"""The decision cycle: perceive -> infer beliefs -> plan (task, then motion; learning
hooks in at retrieval failures) -> compute controls -> act -> the world steps.

A run stops when every goal's veracity reaches the achievement threshold (the
scenario's :threshold, default 0.99), at the cycle limit, when the robot is out of
fuel, or when nothing can make progress (no intention runs, or the controls stay at
zero, for STUCK_CYCLES cycles in a row).

`Agent.step()` runs one cycle and returns its `CycleRecord`; `Agent.run()` steps until
the run ends and returns the `RunResult`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pug.beliefs import BeliefState, Inference
from pug.memory import KnowledgeBase
from pug.motion import MotionPlanner
from pug.state import Goal, Intention, StateProcessor, goal_of
from pug.syntax import ast
from pug.task import GoalNode, TaskPlanner
from pug.trace import Trace

DEFAULT_THRESHOLD = 0.99
DEFAULT_MAX_CYCLES = 1000
STUCK_CYCLES = 25
MAX_LEARNING_PASSES = 8  # re-plans within one cycle after learning; each adds knowledge


@dataclass
class RunResult:
    achieved: bool
    cycles: int
    reason: str
    collisions: int = 0
    fuel: float | None = None
    learned_skills: list[str] = field(default_factory=list)
    learned_concepts: list[str] = field(default_factory=list)
    intentions_used: list[str] = field(default_factory=list)
    goals: list[tuple[str, float]] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)  # learning failures, as messages


class CycleRecord:
    """What one decision cycle did: the beliefs it held, the intentions it executed and
    the controls it sent. Texts are built on first access, so a run that never reads
    them pays nothing."""

    __slots__ = ("cycle", "state", "_intentions", "controls", "done", "reason")

    def __init__(self, cycle: int, state: BeliefState, intentions, controls, *, done=False, reason=None) -> None:
        self.cycle = cycle
        self.state = state  # the BeliefState the cycle planned from (percepts included)
        self._intentions = intentions
        self.controls: dict[tuple[object, str], float] = dict(controls)
        self.done: bool = done  # this cycle ended the run
        self.reason: str | None = reason  # why, when done

    @property
    def beliefs(self) -> dict[str, float]:
        """Belief text -> veracity, in inference order."""
        return {b.text(): b.veracity for b in self.state.all()}

    @property
    def intentions(self) -> list[str]:
        return [i.text() for i in self._intentions]

    def __repr__(self) -> str:
        end = f", done: {self.reason}" if self.done else ""
        return f"<cycle {self.cycle}: {len(self._intentions)} intentions, controls {self.controls}{end}>"


@dataclass
class _RunState:
    """What the cycle carries from one step to the next."""

    next_cycle: int = 0
    collisions: int = 0
    stuck: int = 0
    last_truth: dict | None = None
    used: dict[str, None] = field(default_factory=dict)  # skills executed, in first-use order
    previous: dict[Intention, str] = field(default_factory=dict)  # last cycle's intentions


class Agent:
    def __init__(
        self,
        kb: KnowledgeBase,
        scenario: ast.Scenario,
        world,
        *,
        learner=None,
        trace: Trace | None = None,
        max_cycles: int | None = None,
        reporter=None,
    ) -> None:
        self.kb = kb
        self.scenario = scenario
        self.world = world
        self.learner = learner
        self.trace = trace or Trace(None)
        self.max_cycles = max_cycles or scenario.max_cycles or DEFAULT_MAX_CYCLES
        self.threshold = scenario.threshold if scenario.threshold is not None else DEFAULT_THRESHOLD
        self.goals: list[Goal] = [goal_of(g) for g in scenario.goals]
        self.reporter = reporter
        self.cycle = 0
        self.observers: list = []  # callables given the cycle number at each perception
        self._failing_now: set = set()
        self._failing_before: set = set()
        self._run = _RunState()
        self.result: RunResult | None = None  # set by the cycle that ends the run
        self._compile()

    # ------------------------------------------------------------ compiled layers
    def _compile(self) -> None:
        simulated = self.motion.simulator.states_simulated if hasattr(self, "motion") else 0
        self.inference = Inference(self.kb)
        self.processor = StateProcessor(self.kb, self.inference)
        self.task = TaskPlanner(
            self.processor,
            on_failure=self._retrieval_failure,
            learner=self._learn if self.learner else None,
            threshold=self.threshold,
        )
        self.motion = MotionPlanner(self.processor, self.task, self.threshold)
        self.motion.simulator.states_simulated = simulated  # a count over the whole run
        self.version = self.kb.version

    def _retrieval_failure(self, goal: Goal, where: str) -> None:
        key = (goal, where)
        if key in self._failing_before or key in self._failing_now:
            self._failing_now.add(key)
            return  # already reported while it keeps failing
        self._failing_now.add(key)
        self.trace.emit("retrieval-failure", cycle=self.cycle, goal=goal.text(), where=where)
        if self.reporter:
            self.reporter.retrieval_failure(self.cycle, goal, where)

    def _learn(self, goal: Goal, state: BeliefState, exclude: frozenset, where: str) -> bool:
        return self.learner.learn(goal, state, exclude, where, self.cycle)

    # ------------------------------------------------------------ the cycle
    def run(self) -> RunResult:
        """Step until the run ends (goals achieved, cycle limit, fuel, stuck)."""
        while self.result is None:
            self.step()
        return self.result

    def step(self) -> CycleRecord:
        """One decision cycle: perceive, infer, plan, act, and let the world step.

        The cycle that ends the run (goals achieved, cycle limit, out of fuel, stuck)
        is returned like any other, with `.done` set; stepping after it is an error.
        """
        if self.result is not None:
            raise RuntimeError(f"the run is over ({self.result.reason}); build a new agent to run again")
        r = self._run
        cycle = self.cycle = r.next_cycle
        r.next_cycle += 1
        for observe in self.observers:
            observe(cycle)
        percepts = self.world.perceive()
        state = self.inference.infer(percepts)
        if self._achieved(state):
            self._intention_events(r.previous, [], [], state)
            self._emit_cycle(state, {}, [])
            return self._finish(state, {}, [], True, "goals achieved")
        if self.cycle == self.max_cycles:
            self._emit_cycle(state, {}, [])
            return self._finish(state, {}, [], False, "cycle limit")
        if self.world.out_of_fuel():
            self._emit_cycle(state, {}, [])
            return self._finish(state, {}, [], False, "out of fuel")
        self._failing_before, self._failing_now = self._failing_now | self._failing_before, set()
        planned, trees, state = self._plan(percepts, state)
        self._failing_before = self._failing_now
        # §3.3, first principle: an intention whose affordance is 0 does not execute
        intentions = [i for i in planned if self.processor.skills[i.skill].affordance(i, state) > 0.0]
        controls = self.processor.controls(intentions, state)
        self._intention_events(r.previous, intentions, trees, state)
        r.previous = {i: i.text() for i in intentions}
        for i in intentions:
            r.used.setdefault(i.skill, None)
        self._emit_cycle(state, controls, intentions)
        if self.reporter:
            self.reporter.cycle(self.cycle, state, intentions, controls)
        truth = self.world.truth()
        idle = not intentions or all(abs(v) < 1e-9 for v in controls.values()) or truth == r.last_truth
        r.last_truth = truth
        if idle:
            r.stuck += 1
            if r.stuck >= STUCK_CYCLES:
                return self._finish(state, controls, intentions, False, "stuck: no intention can make progress")
        else:
            r.stuck = 0
        self.world.act(controls)
        for event in self.world.step():
            if event.kind == "collision":
                r.collisions += 1
                self.trace.emit("collision", cycle=self.cycle, entities=list(event.entities))
        return CycleRecord(self.cycle, state, intentions, controls)

    def _finish(self, state: BeliefState, controls, intentions, achieved: bool, reason: str) -> CycleRecord:
        """The run ends on this cycle: build its result and emit the summary."""
        r = self._run
        result = self.result = RunResult(
            achieved=achieved,
            cycles=self.cycle,
            reason=reason,
            collisions=r.collisions,
            fuel=_fuel(self.world),
            learned_skills=[f.name for f in self.kb.learned if isinstance(f, ast.Skill)],
            learned_concepts=[f.name for f in self.kb.learned if isinstance(f, ast.Concept)],
            intentions_used=list(r.used),
            goals=[(g.text(), g.veracity(state)) for g in self.goals],
            failures=list(self.learner.failures) if self.learner else [],
        )
        self.trace.emit(
            "summary",
            achieved=achieved,
            cycles=result.cycles,
            collisions=r.collisions,
            reason=reason,
            fuel=result.fuel,
            learned={"skills": result.learned_skills, "concepts": result.learned_concepts},
        )
        return CycleRecord(self.cycle, state, intentions, controls, done=True, reason=reason)

    def _achieved(self, state: BeliefState) -> bool:
        return all(g.veracity(state) >= self.threshold for g in self.goals)

    def _plan(self, percepts, state: BeliefState):
        """Task then motion planning; after learning, recompile and plan again."""
        for _ in range(MAX_LEARNING_PASSES):
            trees = self.task.plan(self.goals, state, self.threshold)
            intentions = None
            if not self.task.learned:
                intentions = self.motion.plan(trees, state)
            if self.task.learned or self.kb.version != self.version:
                self._compile()
                state = self.inference.infer(percepts)
                continue
            return intentions, trees, state
        trees = self.task.plan(self.goals, state, self.threshold)
        return self.motion.plan(trees, state), trees, state

    # ------------------------------------------------------------ trace
    def _emit_cycle(self, state: BeliefState, controls, intentions: list[Intention]) -> None:
        ctl: dict[str, dict[str, float]] = {}
        for (ident, attr), v in sorted(controls.items(), key=lambda kv: (str(kv[0][0]), kv[0][1])):
            ctl.setdefault(str(ident), {})[attr] = v
        self.trace.emit(
            "cycle",
            cycle=self.cycle,
            entities={str(k): v for k, v in self.world.truth().items()},
            controls=ctl,
            intentions=[i.text() for i in intentions],
            beliefs=[
                {"belief": b.text(), "veracity": b.veracity, **({"utility": b.utility} if b.utility else {})}
                for b in state.all()
            ],
        )

    def _intention_events(
        self, previous: dict, intentions: list[Intention], trees: list[GoalNode], state: BeliefState
    ) -> None:
        now = set(intentions)
        for i in intentions:
            if i not in previous:
                a = self.processor.skills[i.skill].affordance(i, state)
                reason = f"affordance {a:.3f} > 0" if self.processor.skills[i.skill].conditions else "applicable"
                self.trace.emit("intention-started", cycle=self.cycle, intention=i.text(), reason=reason)
                if self.reporter:
                    self.reporter.intention_started(self.cycle, i, reason)
        for i, text in previous.items():
            if i in now:
                continue
            if i.skill not in self.processor.skills:
                reason = "skill removed"
            elif i.target.veracity(state) >= self.threshold:
                reason = "target achieved"
            elif self.processor.skills[i.skill].affordance(i, state) <= 0.0:
                reason = "affordance fell to 0"
            else:
                reason = "no longer in the motion plan"
            self.trace.emit("intention-stopped", cycle=self.cycle, intention=text, reason=reason)
            if self.reporter:
                self.reporter.intention_stopped(self.cycle, text, reason)


def _fuel(world) -> float | None:
    truth = world.truth()
    fuels = [v["fuel"] for v in truth.values() if isinstance(v, dict) and "fuel" in v]
    return fuels[0] if fuels else None
