"""Task planning (paper §2.2, §3.3, §4.4): means-ends analysis from the goals.

For a goal whose veracity is below its threshold, retrieve the skills whose :target
matches it (negated targets for negated goals) and instantiate them. The §3.3
principles decide what runs:

  * an intention whose affordance (the veracity of its :conditions) is 0 is not
    executed; instead its conditions become subgoals, pursued by other skills;
  * one whose affordance lies strictly between 0 and 1 is executed *and* its
    conditions become subgoals, so a supporting skill runs in parallel.

A supporting skill may not set a control already set by an intention above it in the
same branch: controls add up, so it would fight the skill it serves
(docs/semantics.md). Controls are keyed by (entity id, attribute), so two robots'
move rates are two controls. The result is an AND tree of goals and intentions; the executing
intentions form the motion plan handed to motion planning. A goal with no skill is a
*retrieval failure*: an event, and the point where learning hooks in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from pug.beliefs import BeliefState, bind_all, clamp01, instantiate, match_elements
from pug.state import Goal, Intention, StateProcessor, goal_of

MAX_DEPTH = 6
FULL = 1.0 - 1e-9  # a subgoal counts as achieved at (numerically) full veracity


@dataclass
class IntentionNode:
    intention: Intention
    affordance: float
    executing: bool
    subgoals: list[GoalNode] = field(default_factory=list)


@dataclass
class GoalNode:
    goal: Goal
    veracity: float
    options: list[IntentionNode] = field(default_factory=list)
    retrieval_failed: bool = False
    conditions: list[GoalNode] = field(default_factory=list)  # the goal concept's own :conditions (AND)

    def executing(self) -> list[Intention]:
        out: list[Intention] = []
        for sub in self.conditions:
            out.extend(sub.executing())
        for opt in self.options:
            if opt.executing:
                out.append(opt.intention)
            for sub in opt.subgoals:
                out.extend(sub.executing())
        return out

    def lines(self, indent: int = 0) -> list[str]:
        """The tree as text: goals and the intentions serving them."""
        pad = "  " * indent
        mark = " (no skill)" if self.retrieval_failed else ""
        out = [f"{pad}{self.goal.text()} v={self.veracity:.3f}{mark}"]
        for sub in self.conditions:
            out.append(f"{pad}  AND condition")
            out.extend(sub.lines(indent + 2))
        for opt in self.options:
            state = "run" if opt.executing else "wait"
            out.append(f"{pad}  AND {opt.intention.text()} affordance={opt.affordance:.3f} [{state}]")
            for sub in opt.subgoals:
                out.extend(sub.lines(indent + 2))
        return out


# learner hook: (goal, state, excluded (entity id, attribute) controls, where) -> learned anything?
LearnHook = Callable[[Goal, BeliefState, frozenset, str], bool]
FailureHook = Callable[[Goal, str], None]


class TaskPlanner:
    def __init__(
        self,
        processor: StateProcessor,
        *,
        on_failure: FailureHook | None = None,
        learner: LearnHook | None = None,
        threshold: float = FULL,
    ) -> None:
        self.processor = processor
        self.threshold = threshold  # subgoals count as achieved here too
        self.on_failure = on_failure
        self.learner = learner
        self.learned = False  # set when the learner added knowledge during a pass

    def plan(self, goals: list[Goal], state: BeliefState, threshold: float) -> list[GoalNode]:
        self.learned = False
        return [self.expand(g, state, threshold, 0, frozenset(), (), "task-planning") for g in goals]

    def expand(
        self, goal: Goal, state: BeliefState, threshold: float, depth: int, used: frozenset, path: tuple, where: str
    ) -> GoalNode:
        v = goal.veracity(state)
        node = GoalNode(goal, v)
        if v >= threshold or goal in path or depth > MAX_DEPTH:
            return node
        parts = self.parts(goal, state)
        if parts is not None:
            # §2.2's AND tree: the goal concept's :conditions are subgoals of their own,
            # and skills are sought only for what its :veracity still lacks
            own, conditions = parts
            inner = (*path, goal)
            node.conditions = [
                self.expand(c, state, self.threshold, depth + 1, used, inner, where)
                for c in conditions
                if c.veracity(state) < self.threshold
            ]
            if own is not None and own >= threshold:
                return node
        learner = self.learner if parts is None or parts[0] is not None else None  # nothing to analyse
        candidates = self.retrieve(goal, state, used)
        if not candidates and parts is not None and learner is None:
            return node  # the conditions alone make the goal: hand-written skills may serve it too
        if not candidates:
            self._fail(node, goal, where)
            if learner is not None and learner(goal, state, used, where):
                self.learned = True
            return node
        scored = [(self.processor.skills[i.skill].affordance(i, state), i) for i in candidates]
        runnable = self._best_per_control([(a, i) for a, i in scored if a > 0.0])
        path = (*path, goal)
        if runnable:
            for a, i in runnable:
                opt = IntentionNode(i, a, True)
                if a < self.threshold:
                    opt.subgoals = self.subgoals(i, state, depth, used, path, where)
                node.options.append(opt)
            return node
        # No retrieved skill can act here (e.g. a right turn for an object on the left).
        # A skill that could act now beats pursuing another's conditions, so ask the
        # learner first: a retrieval failure too (§4.4's "analogous skill with -").
        if learner is not None:
            self._fail(node, goal, where)
            if learner(goal, state, used, where):
                self.learned = True
                return node
        # principle 1: pursue the conditions of the first skill that can be helped
        fallback = None
        for a, i in scored:
            opt = IntentionNode(i, a, False, self.subgoals(i, state, depth, used, path, where))
            if any(sub.executing() for sub in opt.subgoals):
                node.options.append(opt)
                return node
            fallback = fallback or opt
        if self.learned:
            return node  # a subgoal just learned something: plan again before judging
        if learner is None:
            self._fail(node, goal, where)
        if fallback is not None:
            node.options.append(fallback)
        return node

    def parts(self, goal: Goal, state: BeliefState) -> tuple[float | None, list[Goal]] | None:
        """For a goal on a concept with :conditions: its own :veracity's value (None when
        it has none) and its conditions as goals; None for other goals."""
        cc = self.processor.inference.by_name.get(goal.predicate)
        if cc is None or goal.negated or not any(c.is_concept for c in cc.conditions):
            return None
        env0 = cc.head.match({"id": goal.id}, {})
        if env0 is None:
            return None
        for env in match_elements(cc.elements, state.percepts, env0):
            env = bind_all(cc.binds, env)
            own = clamp01(cc.veracity(env)) if cc.veracity is not None else None
            conditions = [goal_of(c.condition, env) for c in cc.conditions if c.is_concept]
            return own, conditions
        return None

    def _fail(self, node: GoalNode, goal: Goal, where: str) -> None:
        node.retrieval_failed = True
        if self.on_failure is not None:
            self.on_failure(goal, where)

    def subgoals(
        self, intention: Intention, state: BeliefState, depth: int, used: frozenset, path: tuple, where: str
    ) -> list[GoalNode]:
        cskill = self.processor.skills[intention.skill]
        env = intention.bindings()
        used = used | self.controls_of(intention)
        out = []
        if used >= self._all_controls(state):
            return out  # every control is taken higher in this branch: nothing could serve
        for cond in cskill.conditions:
            if not cond.is_concept:
                continue
            sub = goal_of(cond.condition, env)
            if sub.veracity(state) < self.threshold:
                out.append(self.expand(sub, state, self.threshold, depth + 1, used, path, where))
        return out

    def retrieve(self, goal: Goal, state: BeliefState, used: frozenset) -> list[Intention]:
        """Instances of the skills whose target matches the goal, avoiding used controls."""
        out = []
        for skill in self.processor.kb.skills_for(goal.predicate, goal.negated):
            cskill = self.processor.skills.get(skill.name)
            if cskill is None:
                continue
            out.extend(i for i in cskill.instances(state, goal) if not self.controls_of(i) & used)
        return out

    def controls_of(self, intention: Intention) -> frozenset:
        """The (entity id, attribute) controls an intention sets."""
        env = intention.bindings()
        return frozenset((instantiate(c.entity, env), c.attr) for c in self.processor.skills[intention.skill].controls)

    def _all_controls(self, state: BeliefState) -> set:
        """Every (entity id, attribute) control of the perceived entities."""
        return {
            (e.get("id"), attr) for etype, attr in self.processor.kb.controls for e in state.percepts.get(etype, ())
        }

    def _best_per_control(self, scored: list[tuple[float, Intention]]) -> list[tuple[float, Intention]]:
        """Among runnable intentions for one goal, keep the one with the highest
        affordance per set of controls (ties: definition order)."""
        best: dict[frozenset, tuple[float, Intention]] = {}
        for a, i in scored:
            key = self.controls_of(i)
            if key not in best or a > best[key][0]:
                best[key] = (a, i)
        return list(best.values())
