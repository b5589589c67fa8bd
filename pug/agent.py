"""The decision cycle: perceive -> infer beliefs -> plan (task, then motion; learning
hooks in at retrieval failures) -> compute controls -> act -> the world steps.

A run stops when every goal's veracity reaches the achievement threshold (the
scenario's :threshold, default 0.99), at the cycle limit, when the robot is out of
fuel, or when nothing can make progress (pug.stops: controls that cancel, or nothing
running or changing).

Everything the run reports goes out once, as plain records, on its event bus
(pug.events): the trace, the console story and plots subscribe there. Costly records
(a cycle's beliefs, plan trees, motion-plan candidates, simulated states) are built
only when a subscriber wants them.

`Agent.step()` runs one cycle and returns its `CycleRecord`; `Agent.run()` steps until
the run ends and returns the `RunResult`.
"""

from __future__ import annotations

import contextlib
import gc
from dataclasses import dataclass, field

from pug import scope
from pug.beliefs import BeliefState, Inference
from pug.events import PERCEIVE, PLAN, SIMULATION, Bus
from pug.memory import KnowledgeBase
from pug.motion import MotionPlanner
from pug.state import Goal, Intention, StateProcessor, goal_of
from pug.stops import StopWatch
from pug.syntax import ast
from pug.task import GoalNode, TaskPlanner
from pug.trace import Trace, finite, tree_record

DEFAULT_THRESHOLD = 0.99
DEFAULT_MAX_CYCLES = 1000
MAX_LEARNING_PASSES = 8  # re-plans within one cycle after learning; each adds knowledge
# A run allocates millions of short-lived beliefs (each simulated state's), while what
# lives long (the compiled layers, their constants) is a large heap that every full
# collection walks: CPython's default (the oldest generation every 10 middle ones) made
# a third of a corridor instance's CPU time the collector's. During run() the oldest
# generation waits this many middle collections; memory stays within a few per cent.
FULL_COLLECTION_EVERY = 1000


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

    __slots__ = ("cycle", "state", "_intentions", "controls", "done", "reason", "_inference")

    def __init__(
        self, cycle: int, state: BeliefState, intentions, controls, *, done=False, reason=None, inference=None
    ) -> None:
        self._inference = inference  # the Inference of the cycle, to complete `state` on demand
        self.cycle = cycle
        self.state = state  # the BeliefState the cycle planned from (percepts included)
        self._intentions = intentions
        self.controls: dict[tuple[object, str], float] = dict(controls)
        self.done: bool = done  # this cycle ended the run
        self.reason: str | None = reason  # why, when done

    @property
    def beliefs(self) -> dict[str, float]:
        """Belief text -> veracity, in inference order: every concept's, also those the
        cycle itself did not need (Agent._demand)."""
        if self._inference is not None:
            self._inference.complete(self.state)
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
    stops: StopWatch = field(default_factory=StopWatch)
    used: dict[str, None] = field(default_factory=dict)  # skills executed, in first-use order
    previous: dict[Intention, None] = field(default_factory=dict)  # last cycle's intentions, in order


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
        bus: Bus | None = None,
        options: dict | None = None,
    ) -> None:
        self.kb = kb
        self.scenario = scenario
        self.world = world
        self.learner = learner
        self.bus = bus if bus is not None else Bus()
        for subscriber in (trace, reporter):  # conveniences: both just subscribe
            if subscriber is not None:
                subscriber.subscribe(self.bus)
        self.options = dict(options or {})  # how the run was asked for, for the trace header
        self.max_cycles = max_cycles or scenario.max_cycles or DEFAULT_MAX_CYCLES
        self.threshold = scenario.threshold if scenario.threshold is not None else DEFAULT_THRESHOLD
        self.goals: list[Goal] = [goal_of(g) for g in scenario.goals]
        self.cycle = 0
        self._judged: list = []  # (intentions, trajectory, value) simulated this cycle, when a plan is traced
        self._failing_now: set = set()
        self._failing_before: set = set()
        self._run = _RunState()
        self.result: RunResult | None = None  # set by the cycle that ends the run
        self._compile()

    # ------------------------------------------------------------ compiled layers
    def _compile(self) -> None:
        simulated = self.motion.simulator.states_simulated if hasattr(self, "motion") else 0
        self.inference = Inference(self.kb, previous=getattr(self, "inference", None))
        self._demands: dict[Goal | None, frozenset[str] | None] = {}  # detour -> what a cycle reads
        self.processor = StateProcessor(self.kb, self.inference)
        self.task = TaskPlanner(
            self.processor,
            on_failure=self._retrieval_failure,
            learner=self._learn if self.learner else None,
            threshold=self.threshold,
        )
        previous = getattr(self, "motion", None)
        self.motion = MotionPlanner(self.processor, self.task, self.threshold, on_side=self._side)
        if previous is not None:
            self.motion.carry(previous)
        self.motion.simulator.states_simulated = simulated  # a count over the whole run
        self.version = self.kb.version
        if self.bus.wants(PLAN):
            self._watch_simulation()

    def _demand(self) -> frozenset[str] | None:
        """The concepts a cycle reads (None: every concept). A trace's cycle record
        lists every belief, so then all of them; otherwise the goals, the motives'
        heads and conditions, the processes' conditions and a detour under way, closed
        over what the task planner can reach from them: each concept's conditions
        (subgoals, maintenance subgoals), and the conditions and targets of the skills
        serving any of these, of either sign. Readers that may look at any concept —
        the learner, the detour's choice, a record's `beliefs` — complete the state
        first (`Inference.complete`); tests/test_demand.py holds the values read equal
        to full inference's."""
        if self.bus.wants("cycle"):
            return None
        detour = self.motion.detour
        if detour in self._demands:
            return self._demands[detour]
        kb = self.kb
        roots = {g.predicate for g in self.goals} | {m.head.type for m in kb.motives}
        roots |= {scope.condition_pattern(c).type for m in kb.motives for c in m.conditions}
        roots |= {scope.condition_pattern(c).type for p in kb.processes.values() for c in p.conditions}
        if detour is not None:
            roots.add(detour.predicate)
        read: set[str] = set()
        frontier = roots
        while frontier:  # the concepts' closure, then the conditions of the skills serving them
            read |= self.inference.needed_for(frontier)
            frontier = {
                t
                for name in read
                for skill in (*kb.skills_for(name, False), *kb.skills_for(name, True))
                for c in skill.conditions
                if (t := scope.condition_pattern(c).type) in kb.concepts
            } - read
        out = self._demands[detour] = None if read >= set(kb.concepts) else frozenset(read)
        return out

    def _watch_simulation(self) -> None:
        """Record every candidate the motion planner simulates: each one passes through
        the simulator's rollout, so watching it there leaves the planner untouched."""
        simulator, motion, judged = self.motion.simulator, self.motion, self._judged
        rollout = simulator.rollout

        def recorded(state, intentions, goals=(), threshold=1.0, horizon=None):
            trajectory = rollout(state, intentions, goals, threshold, horizon)
            judged.append((list(intentions), trajectory, motion.value(trajectory, list(goals))))
            return trajectory

        simulator.rollout = recorded

    def _side(self, side) -> None:
        """The motion plan took one side of a control its intentions pulled opposite ways."""
        self.bus.emit("side", cycle=self.cycle, **side.record())

    def _retrieval_failure(self, goal: Goal, where: str) -> None:
        key = (goal, where)
        if key in self._failing_before or key in self._failing_now:
            self._failing_now.add(key)
            return  # already reported while it keeps failing
        self._failing_now.add(key)
        self.bus.emit("retrieval-failure", cycle=self.cycle, goal=goal.text(), where=where)

    def _learn(self, goal: Goal, state: BeliefState, exclude: frozenset, where: str) -> bool:
        return self.learner.learn(goal, self.inference.complete(state), exclude, where, self.cycle)

    # ------------------------------------------------------------ the cycle
    def run(self) -> RunResult:
        """Step until the run ends (goals achieved, cycle limit, fuel, stuck)."""
        with _full_collections_rarely():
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
        if cycle == 0:
            self._emit_header()
        self.bus.emit(PERCEIVE, cycle=cycle)
        percepts = self.world.perceive()
        state = self.inference.infer(percepts, self._demand())
        if self._achieved(state):
            self._intention_events(r.previous, [], [], state)
            self._emit_cycle(state, {}, [], ended=True)
            return self._finish(state, {}, [], True, "goals achieved")
        if self.cycle == self.max_cycles:
            self._emit_cycle(state, {}, [], ended=True)
            return self._finish(state, {}, [], False, "cycle limit")
        if self.world.out_of_fuel():
            self._emit_cycle(state, {}, [], ended=True)
            # a world that ends for another reason (a Gymnasium episode) says why
            return self._finish(state, {}, [], False, getattr(self.world, "stop_reason", "out of fuel"))
        self._failing_before, self._failing_now = self._failing_now | self._failing_before, set()
        planned, trees, state = self._plan(percepts, state)
        self._failing_before = self._failing_now
        # §3.3, first principle: an intention whose affordance is 0 does not execute
        affordances = self.motion.affordances  # (the plan's, worked out in the state it planned in)
        intentions = [i for i in planned if affordances[i] > 0.0]
        controls = self.processor.controls(intentions, state)
        traced = self.bus.wants(PLAN)
        contributions = self._contributions(intentions, state, everything=traced)
        self._intention_events(r.previous, intentions, trees, state)
        r.previous = dict.fromkeys(intentions)
        for i in intentions:
            r.used.setdefault(i.skill, None)
        self._emit_cycle(state, controls, intentions, affordances)
        if traced:
            self._emit_plan(state, trees, planned, intentions, contributions)
        stop, notices = r.stops.observe(
            cycle,
            intentions,
            controls,
            contributions,
            lambda: self._progress(intentions, state),
            self.world.truth(),
            lambda: self._coasting(intentions, state),
        )
        for cancel in notices:
            self.bus.emit("cancel", cycle=cycle, **cancel.record(), text=cancel.text())
        if stop is not None:
            return self._finish(state, controls, intentions, False, stop.reason, stop.cause)
        self.world.act(controls)
        for event in self.world.step():
            if event.kind == "collision":
                r.collisions += 1
                self.bus.emit("collision", cycle=self.cycle, entities=list(event.entities))
        return CycleRecord(self.cycle, state, intentions, controls, inference=self.inference)

    def _progress(self, intentions: list[Intention], state: BeliefState) -> float:
        """The goals' and the running intentions' targets' veracities, summed (the stop
        rule's measure of progress; asked for only while controls cancel)."""
        targets = dict.fromkeys(self.goals) | dict.fromkeys(i.target for i in intentions)
        return sum(g.veracity(state) for g in targets)

    def _coasting(self, intentions: list[Intention], state: BeliefState) -> bool:
        """Whether the agent's own processes, under these intentions, carry the world to
        the goals before the cycle limit (the stop rule asks before an idle stop)."""
        left = self.max_cycles - self.cycle
        rollout = self.motion.simulator.rollout(state, intentions, self.goals, self.threshold, horizon=left)
        return bool(rollout.states) and self._achieved(rollout.states[-1])

    def _contributions(self, intentions: list[Intention], state: BeliefState, *, everything: bool) -> dict:
        """(entity, attribute) -> [(intention text, its value)]: only where two running
        intentions drive the same attribute (all of them when the plan is traced)."""
        skills = self.processor.skills
        if not everything:
            seen: set = set()
            shared = False
            for i in intentions:
                attrs = skills[i.skill].control_attrs
                shared = shared or not seen.isdisjoint(attrs)
                seen |= attrs
            if not shared:
                return {}
        out: dict = {}
        for i in intentions:
            for ident, attr, value in skills[i.skill].control_values(i, state):
                out.setdefault((ident, attr), []).append((i.text(), value))
        return out

    def _finish(
        self, state: BeliefState, controls, intentions, achieved: bool, reason: str, cause: dict | None = None
    ) -> CycleRecord:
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
        self.bus.emit("stop", cycle=self.cycle, achieved=achieved, reason=reason, cause=cause)
        self.bus.emit(
            "summary",
            achieved=achieved,
            cycles=result.cycles,
            collisions=r.collisions,
            reason=reason,
            fuel=result.fuel,
            learned={"skills": result.learned_skills, "concepts": result.learned_concepts},
        )
        return CycleRecord(self.cycle, state, intentions, controls, done=True, reason=reason, inference=self.inference)

    def _achieved(self, state: BeliefState) -> bool:
        return all(g.veracity(state) >= self.threshold for g in self.goals)

    def _plan(self, percepts, state: BeliefState):
        """Task then motion planning; after learning, recompile and plan again."""
        for _ in range(MAX_LEARNING_PASSES):
            self._judged.clear()  # candidates judged before learning are not this cycle's plan
            trees = self.task.plan(self.goals, state, self.threshold)
            intentions = None
            if not self.task.learned:
                intentions = self.motion.plan(trees, state)
            if self.task.learned or self.kb.version != self.version:
                self._compile()
                state = self.inference.infer(percepts, self._demand())
                continue
            return intentions, trees, state
        trees = self.task.plan(self.goals, state, self.threshold)
        return self.motion.plan(trees, state), trees, state

    # ------------------------------------------------------------ records
    def _emit_header(self) -> None:
        if not self.bus.wants("header"):
            return
        import hashlib

        from pug import __version__

        sources = getattr(self.kb, "sources", {}) or {}
        self.bus.emit(
            "header",
            pug_version=__version__,
            scenario=self.scenario.name,
            world=self.scenario.world,
            scenario_file=self.scenario.span.file if self.scenario.span else None,
            knowledge=[
                {"file": str(f), "sha256": hashlib.sha256(text.encode("utf-8")).hexdigest()}
                for f, text in sources.items()
            ],
            goals=[g.text() for g in self.goals],
            options={
                "learn": self.learner is not None,
                "max_cycles": self.max_cycles,
                "threshold": self.threshold,
                **self.options,
            },
            seed=self.options.get("seed"),
        )

    def _emit_cycle(
        self, state: BeliefState, controls, intentions: list[Intention], affordances=None, ended=False
    ) -> None:
        """`ended`: the run ends on this cycle before planning (goals, limit, fuel)."""
        if not self.bus.wants("cycle"):
            return
        extra = {"ended": True} if ended else {}
        self.bus.emit(
            "cycle",
            cycle=self.cycle,
            entities={str(k): v for k, v in self.world.truth().items()},
            controls=_by_entity(controls),
            intentions=[i.text() for i in intentions],
            beliefs=[{"belief": b.text(), "veracity": b.veracity, "utility": b.utility} for b in state.all()],
            goals=[{"goal": g.text(), "veracity": g.veracity(state)} for g in self.goals],
            affordances={i.text(): a for i, a in (affordances or {}).items()},
            **extra,
        )

    def _emit_plan(self, state, trees: list[GoalNode], planned, intentions, contributions) -> None:
        """The task plan's AND trees, the motion planner's candidates and choice, and who
        set each control (trace level `plans`); their simulated states (`simulation`)."""
        chosen = set(intentions)
        judged, self._judged[:] = list(self._judged), []
        maintenance = [n for n in self.motion.maintenance if any(i in chosen for i in n.executing())]
        skills = self.processor.skills
        now = (state, lambda i: skills[i.skill].affordance(i, state) if i.skill in skills else 0.0)
        base = [i for t in trees for i in t.executing()]
        base = list(dict.fromkeys(base))
        if not judged:
            mode = "unsimulated"  # no belief a motive could value below zero
        elif self.motion.searched_now:
            mode = "search"  # even when it picked the plan already in force
        elif planned == base and any(c == base and not t.negatives for c, t, _v in judged):
            mode = "task plan"  # the task plan's own intentions are predicted safe
        else:
            mode = "kept"  # the plan committed by an earlier search, re-simulated and still safe
        candidates = []
        for cand, trajectory, value in judged:
            candidates.append(
                {
                    "intentions": [i.text() for i in cand],
                    "utility": finite(trajectory.utility),
                    "value": finite(value),
                    "steps": len(trajectory.states),
                    "negatives": [
                        {"step": t, "belief": b.text(), "utility": b.utility} for t, b in trajectory.negatives[:5]
                    ],
                    "chosen": cand == list(planned),
                }
            )
        self.bus.emit(
            PLAN,
            cycle=self.cycle,
            threshold=self.threshold,
            tree=[tree_record(t, chosen, self.threshold) for t in trees],
            maintenance=[tree_record(n, chosen, self.threshold, now) for n in maintenance],
            mode=mode,
            candidates=candidates,
            chosen=[i.text() for i in planned],
            running=[i.text() for i in intentions],
            contributions=[
                {"entity": str(ident), "attribute": attr, "intention": text, "value": value}
                for (ident, attr), parts in contributions.items()
                for text, value in parts
            ],
        )
        if self.bus.wants(SIMULATION):
            self.bus.emit(
                SIMULATION,
                cycle=self.cycle,
                candidates=[
                    {
                        "intentions": [i.text() for i in cand],
                        "states": [
                            {"entities": _entities(s.percepts), "utility": s.utility()} for s in trajectory.states
                        ],
                    }
                    for cand, trajectory, _value in judged
                ],
            )

    def _intention_events(
        self, previous: dict, intentions: list[Intention], trees: list[GoalNode], state: BeliefState
    ) -> None:
        if len(previous) == len(intentions) and all(i in previous for i in intentions):
            return  # the same intentions as last cycle: nothing started or stopped
        now = set(intentions)
        for i in intentions:
            if i not in previous:
                a = self.processor.skills[i.skill].affordance(i, state)
                reason = f"affordance {a:.3f} > 0" if self.processor.skills[i.skill].conditions else "applicable"
                self.bus.emit("intention-started", cycle=self.cycle, intention=i.text(), reason=reason)
        for i in previous:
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
            self.bus.emit("intention-stopped", cycle=self.cycle, intention=i.text(), reason=reason)


def _by_entity(controls) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for (ident, attr), v in sorted(controls.items(), key=lambda kv: (str(kv[0][0]), kv[0][1])):
        out.setdefault(str(ident), {})[attr] = v
    return out


def _entities(percepts) -> dict[str, dict]:
    """Percepts as id -> attributes (a simulated state's entities)."""
    return {str(e["id"]): {k: v for k, v in e.items() if k != "id"} for rows in percepts.values() for e in rows}


def _fuel(world) -> float | None:
    truth = world.truth()
    fuels = [v["fuel"] for v in truth.values() if isinstance(v, dict) and "fuel" in v]
    return fuels[0] if fuels else None


@contextlib.contextmanager
def _full_collections_rarely():
    """The garbage collector's oldest generation collected rarely, then as it was."""
    thresholds = gc.get_threshold()
    gc.set_threshold(thresholds[0], thresholds[1], max(thresholds[2], FULL_COLLECTION_EVERY))
    try:
        yield
    finally:
        gc.set_threshold(*thresholds)
