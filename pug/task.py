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
from pug.expr import _build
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


@dataclass
class _Plan:
    """The last plan's trees and the outcomes that shaped them, in the order expansion
    met them (see TaskPlanner.plan)."""

    key: tuple  # (goals, threshold, the layer the state was inferred by)
    trees: list[GoalNode]
    checks: list[tuple]
    replay: Callable[[BeliefState], bool] | None = None  # the checks as code, once replayed (straight_replay)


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
        self.learner = None if learner is None else self._unrepeatable(learner)
        self.learned = False  # set when the learner added knowledge during a pass
        self._checks: list[tuple] | None = None  # outcomes recorded while plan() expands
        self._last: _Plan | None = None
        self._retrieved: dict[tuple, list[Intention]] = {}  # (goal, used) -> instances, per layer
        self._retrieved_layer: object = None
        # intention -> the controls it sets, and the sign it pulls each one (0: a set value)
        self._controls_of: dict[Intention, tuple[frozenset, dict]] = {}
        self.reused = 0  # plans that reused the last tree

    def _unrepeatable(self, learner: LearnHook) -> LearnHook:
        """The learner hook, marking the plan being recorded as one not to replay: a
        replay would skip the learner's attempt."""

        def learn(goal: Goal, state: BeliefState, used: frozenset, where: str) -> bool:
            self._checks = None
            return learner(goal, state, used, where)

        return learn

    def plan(self, goals: list[Goal], state: BeliefState, threshold: float) -> list[GoalNode]:
        """The AND trees of the goals. Expansion depends on the state only through a few
        outcomes (a goal's veracity against its threshold, the instances retrieved, each
        candidate's affordance being 0, partial or full, which one wins a control), which
        it records. While the entities' layout is the same, the last trees are kept when
        every recorded outcome comes out the same again: then expansion would build the
        same tree, so only its veracities and affordances are refreshed."""
        self.learned = False
        key = (tuple(goals), threshold, state.layer)
        last = self._last
        if last is not None and last.key == key and state.layer is not None and self._replayed(last, state):
            self.reused += 1
            return last.trees
        self._last = None
        self._checks = checks = []
        try:
            trees = [self.expand(g, state, threshold, 0, frozenset(), (), "task-planning") for g in goals]
        finally:
            recorded, self._checks = self._checks, None
        if recorded is checks and not self.learned and state.layer is not None:
            self._last = _Plan(key, trees, checks)
        return trees

    def _replayed(self, last: _Plan, state: BeliefState) -> bool:
        """Whether the last plan's outcomes hold again (its trees refreshed if so). Its
        checks become code once they have held: a tree that breaks mostly breaks on the
        next cycle, and compiling it then would be wasted."""
        if last.replay is not None:
            return last.replay(state)
        if not self._replay(last.checks, state):
            return False
        last.replay = straight_replay(self, last.checks)
        return True

    def _replay(self, checks: list[tuple], state: BeliefState) -> bool:
        """Whether every recorded outcome holds in `state`; if so the trees' veracities
        and affordances are refreshed and their retrieval failures reported again. The
        reference for `straight_replay`'s code, which plan() runs (tests/test_reuse.py
        holds the two equal)."""
        failures = []
        for check in checks:
            kind = check[0]
            if kind == "v":  # ("v", goal, threshold, below?, node or None)
                _, goal, threshold, below, node = check
                v = goal.veracity(state)
                if (v < threshold) != below:
                    return False
                if node is not None:
                    node.veracity = v
            elif kind == "score":  # ("score", candidates, classes, kept or None, nodes)
                _, candidates, classes, kept, nodes = check
                affordances = self._scores(candidates, state)
                if self._classes(affordances) != classes:
                    return False
                if kept is not None and self._kept(candidates, affordances) != kept:
                    return False  # two candidates share controls: the better one runs
                by_intention = dict(zip(candidates, affordances, strict=True))
                for opt in nodes:
                    opt.affordance = by_intention[opt.intention]
            elif kind == "retrieve":  # ("retrieve", goal, used, own, candidates)
                _, goal, used, own, candidates = check
                if self.retrieve(goal, state, used, own) != candidates:
                    return False
            elif kind == "parts":  # ("parts", goal, threshold, outcome)
                _, goal, threshold, outcome = check
                if self._parts_outcome(self.parts(goal, state), threshold) != outcome:
                    return False
            else:  # ("fail", goal, where)
                failures.append(check[1:])
        for goal, where in failures:
            if self.on_failure is not None:
                self.on_failure(goal, where)
        return True

    def _note(self, *check) -> None:
        if self._checks is not None:
            self._checks.append(check)

    def _below(self, goal: Goal, state: BeliefState, threshold: float, node: GoalNode | None = None) -> bool:
        """goal.veracity(state) < threshold, recorded."""
        v = goal.veracity(state)
        if node is not None:
            node.veracity = v
        self._note("v", goal, threshold, v < threshold, node)
        return v < threshold

    def _scores(self, candidates: list[Intention], state: BeliefState) -> list[float]:
        skills = self.processor.skills
        return [skills[i.skill].affordance(i, state) for i in candidates]

    def _classes(self, affordances: list[float]) -> tuple:
        """What §3.3 reads off an affordance: 0 (wait), partial (run, pursue its
        conditions) or full (run)."""
        return tuple((a > 0.0, a < self.threshold) for a in affordances)

    @staticmethod
    def _parts_outcome(parts, threshold: float):
        if parts is None:
            return None
        own, conditions = parts
        return own is None, own is not None and own >= threshold, tuple(conditions)

    def expand(
        self,
        goal: Goal,
        state: BeliefState,
        threshold: float,
        depth: int,
        used: frozenset,
        path: tuple,
        where: str,
        own: frozenset = frozenset(),
    ) -> GoalNode:
        """The AND node of a goal. `own`: (control, sign) pairs of the waiting intention
        whose affordance `goal` is; a skill pulling only those may serve it although
        they are in `used` (see `subgoals`)."""
        node = GoalNode(goal, 0.0)
        if not self._below(goal, state, threshold, node) or goal in path or depth > MAX_DEPTH:
            return node
        parts = self.parts(goal, state)
        if self._composite(goal) is not None:  # otherwise parts are None whatever the state
            self._note("parts", goal, threshold, self._parts_outcome(parts, threshold))
        if parts is not None:
            # §2.2's AND tree: the goal concept's :conditions are subgoals of their own,
            # and skills are sought only for what its :veracity still lacks
            own, conditions = parts
            inner = (*path, goal)
            node.conditions = self._in_turn(
                [
                    self.expand(c, state, self.threshold, depth + 1, used, inner, where)
                    for c in conditions
                    if self._below(c, state, self.threshold)
                ]
            )
            if own is not None and own >= threshold:
                return node
        learner = self.learner if parts is None or parts[0] is not None else None  # nothing to analyse
        candidates = self.retrieve(goal, state, used, own)
        if not candidates and parts is not None and learner is None:
            return node  # the conditions alone make the goal: hand-written skills may serve it too
        if not candidates:
            self._fail(node, goal, where)
            if learner is not None and learner(goal, state, used, where):
                self.learned = True
            return node
        affordances = self._scores(candidates, state)
        scored = list(zip(affordances, candidates, strict=True))
        runnable = self._best_per_control([(a, i) for a, i in scored if a > 0.0])
        nodes: list[IntentionNode] = []  # those showing an affordance, refreshed on replay
        kept = [i for _a, i in runnable] if self._contested(candidates) else None
        self._note("score", candidates, self._classes(affordances), kept, nodes)
        path = (*path, goal)
        if runnable:
            for a, i in runnable:
                opt = IntentionNode(i, a, True)
                nodes.append(opt)
                if a < self.threshold:
                    opt.subgoals = self.subgoals(i, state, depth, used, path, where)
                node.options.append(opt)
            return node
        # No retrieved skill can act here. Principle 1 (§3.3's 120° example: the move
        # waits while a turn raises its affordance): pursue the conditions of the first
        # skill that can be helped. Only when none can (a right turn for an object on
        # the left) is it a retrieval failure, and the learner may add §4.4's
        # "analogous skill with -"; learning it first made a robot whose target starts
        # behind it learn to back all the way (docs/semantics.md §4). But a danger to
        # keep away from learns the other sign first: taking a waiting
        # skill's conditions there left the margin's move pulling against the approach
        # (obstacles seeds 409, 490, 772, 934; docs/semantics.md §4)
        if goal.negated and self._learn_other_sign(learner, node, goal, state, used, where):
            return node
        fallback = None
        for a, i in scored:
            opt = IntentionNode(i, a, False, self.subgoals(i, state, depth, used, path, where, waiting=True))
            nodes.append(opt)
            if any(sub.executing() for sub in opt.subgoals):
                node.options.append(opt)
                return node
            fallback = fallback or opt
        if self.learned:
            return node  # a subgoal just learned something: plan again before judging
        if not goal.negated and self._learn_other_sign(learner, node, goal, state, used, where):
            return node
        if learner is None:
            self._fail(node, goal, where)
        if fallback is not None:
            node.options.append(fallback)
        return node

    def _learn_other_sign(self, learner, node: GoalNode, goal: Goal, state: BeliefState, used, where) -> bool:
        """A retrieval failure for goal: whether the learner added a skill (§4.4's
        "analogous skill with -"); plan again then."""
        if learner is None:
            return False
        self._fail(node, goal, where)
        if not learner(goal, state, used, where):
            return False
        self.learned = True
        return True

    def parts(self, goal: Goal, state: BeliefState) -> tuple[float | None, list[Goal]] | None:
        """For a goal on a concept with :conditions: its own :veracity's value (None when
        it has none) and its conditions as goals; None for other goals."""
        cc = self._composite(goal)
        if cc is None:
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

    def _composite(self, goal: Goal):
        """The compiled concept of a goal that has concept :conditions, else None."""
        cc = self.processor.inference.by_name.get(goal.predicate)
        if cc is None or goal.negated or not any(c.is_concept for c in cc.conditions):
            return None
        return cc

    def _fail(self, node: GoalNode, goal: Goal, where: str) -> None:
        node.retrieval_failed = True
        self._note("fail", goal, where)
        if self.on_failure is not None:
            self.on_failure(goal, where)

    def subgoals(
        self,
        intention: Intention,
        state: BeliefState,
        depth: int,
        used: frozenset,
        path: tuple,
        where: str,
        *,
        waiting: bool = False,
    ) -> list[GoalNode]:
        """The intention's conditions below threshold, expanded, its controls taken for
        the branch below. An intention that waits (affordance 0) sets nothing, so a
        skill pulling its own controls its own way may still serve its affordance
        directly: it only starts what the intention will do (a pump primed by the very
        strokes that later deliver, tests/domains/primer.pug); the learner learns one
        only where no other control changes what the affordance reads and the
        intention's gate is shut (`learn._shut`)."""
        cskill = self.processor.skills[intention.skill]
        env = intention.bindings()
        mine = self.controls_of(intention)
        used = used | mine
        own = frozenset(self._control_signs(intention)[1].items()) if waiting else frozenset()
        out = []
        if used >= self._all_controls(state) and not own:
            return out  # every control is taken higher in this branch: nothing could serve
        for cond in cskill.conditions:
            if not cond.is_concept:
                continue
            sub = goal_of(cond.condition, env)
            if self._below(sub, state, self.threshold):
                out.append(self.expand(sub, state, self.threshold, depth + 1, used, path, where, own))
        return out

    def retrieve(
        self, goal: Goal, state: BeliefState, used: frozenset, own: frozenset = frozenset()
    ) -> list[Intention]:
        """Instances of the skills whose target matches the goal, avoiding used controls
        (but for one pulling only `own` ones their own way, see `subgoals`). Worked out
        once per layout when every such skill's instances depend only on it."""
        layer = state.layer
        if layer is not None and layer is self._retrieved_layer:
            found = self._retrieved.get((goal, used, own))
            if found is not None:
                return found  # no check to record: a replay is for the same layer
        out = []
        static = layer is not None
        for skill in self.processor.kb.skills_for(goal.predicate, goal.negated):
            cskill = self.processor.skills.get(skill.name)
            if cskill is None:
                continue
            static = static and cskill.layout_only(layer)
            out.extend(
                i
                for i in cskill.instances(state, goal)
                if not self.controls_of(i) & used or (own and set(self._control_signs(i)[1].items()) <= own)
            )
        if static:
            if layer is not self._retrieved_layer:
                self._retrieved, self._retrieved_layer = {}, layer
            self._retrieved[(goal, used, own)] = out
        else:
            self._note("retrieve", goal, used, own, out)
        return out

    def controls_of(self, intention: Intention) -> frozenset:
        """The (entity id, attribute) controls an intention sets."""
        return self._control_signs(intention)[0]

    def _control_signs(self, intention: Intention) -> tuple[frozenset, dict]:
        out = self._controls_of.get(intention)
        if out is None:
            env = intention.bindings()
            signs = {
                (instantiate(c.entity, env), c.attr): c.sign for c in self.processor.skills[intention.skill].controls
            }
            out = self._controls_of[intention] = (frozenset(signs), signs)
        return out

    def _all_controls(self, state: BeliefState) -> set:
        """Every (entity id, attribute) control of the perceived entities."""
        return {
            (e.get("id"), attr) for etype, attr in self.processor.kb.controls for e in state.percepts.get(etype, ())
        }

    def _in_turn(self, conditions: list[GoalNode]) -> list[GoalNode]:
        """An AND node's conditions, each dropped (it waits) while its intentions would
        pull a control the other way from an earlier condition's: run in parallel they
        could only cancel (docs/semantics.md §3.3, heat the kiln, then cool it)."""
        pulls: dict[tuple, float] = {}
        kept = []
        for node in conditions:
            mine = {k: s for i in node.executing() for k, s in self._control_signs(i)[1].items() if s}
            if any(pulls.get(k, s) != s for k, s in mine.items()):
                continue
            pulls.update(mine)
            kept.append(node)
        return kept

    def _contested(self, candidates: list[Intention]) -> bool:
        """Whether two candidates set the same controls (then affordances pick one)."""
        keys = [self.controls_of(i) for i in candidates]
        return len(set(keys)) < len(keys)

    def _kept(self, candidates: list[Intention], affordances: list[float]) -> list[Intention]:
        """The runnable candidates, the better one of each set of shared controls."""
        runnable = [(a, i) for a, i in zip(affordances, candidates, strict=True) if a > 0.0]
        return [i for _a, i in self._best_per_control(runnable)]

    def _best_per_control(self, scored: list[tuple[float, Intention]]) -> list[tuple[float, Intention]]:
        """Among runnable intentions for one goal, keep the one with the highest
        affordance per set of controls (ties: definition order)."""
        best: dict[frozenset, tuple[float, Intention]] = {}
        for a, i in scored:
            key = self.controls_of(i)
            if key not in best or a > best[key][0]:
                best[key] = (a, i)
        return list(best.values())


def straight_replay(planner: TaskPlanner, checks: list[tuple]) -> Callable[[BeliefState], bool]:
    """`planner._replay(checks, state)` as one generated function of the state: each
    goal's veracity and each candidate's affordance read straight off the belief
    tables (the conjunction rule of `CSkill.affordance`, unrolled where its plan is
    table look-ups), and every recorded outcome compared with a constant, in the
    order the reference meets them, so a replay that fails stops where it does."""
    consts: dict[str, object] = {"PL": planner}
    skills = planner.processor.skills

    def const(value: object) -> str:
        name = f"K{len(consts)}"
        consts[name] = value
        return name

    body: list[str] = []
    fails: list[tuple] = []

    def read(predicate: str, ident: object, out: str, missing: str, negated: bool) -> None:
        """`out` = the belief's veracity (1 - it when negated), `missing` without one."""
        body.append(f"T = B.get({const(predicate)})")
        body.append(f"b = T.get({const(ident)}) if T else None")
        if negated:
            body.append(f"{out} = 1.0 - b.veracity if b is not None else {missing}")
        else:
            body.append(f"{out} = b.veracity if b is not None else {missing}")

    for check in checks:
        kind = check[0]
        if kind == "v":  # the goal's veracity on the recorded side of its threshold
            _, goal, threshold, below, node = check
            read(goal.predicate, goal.id, "v", "1.0" if goal.negated else "0.0", goal.negated)
            body.append(f"if {'not ' if below else ''}v < {const(threshold)}: return False")
            if node is not None:
                body.append(f"{const(node)}.veracity = v")
        elif kind == "score":  # every candidate's affordance in its recorded class
            _, candidates, classes, kept, nodes = check
            names = []
            for j, i in enumerate(candidates):
                a = f"a{len(body)}_{j}"
                names.append(a)
                plan = skills[i.skill].lookups(i)
                if plan is None:
                    body.append(f"{a} = {const(skills[i.skill].affordance)}({const(i)}, state)")
                    continue
                # a missing belief that is not negated makes the conjunction 0: as a
                # veracity of 0 it does too, the minimum never rising again
                body.append("m = 1.0")
                for predicate, ident, negated in plan:
                    read(predicate, ident, "w", "1.0" if negated else "0.0", negated)
                    body.append("if w < m: m = w")
                body.append(f"{a} = m if m > 0.0 else 0.0")
            tests = []
            for a, (runs, partial) in zip(names, classes, strict=True):
                tests.append(f"not {a} > 0.0" if runs else f"{a} > 0.0")
                tests.append(
                    f"not {a} < {const(planner.threshold)}" if partial else f"{a} < {const(planner.threshold)}"
                )
            if tests:
                body.append(f"if {' or '.join(tests)}: return False")
            if kept is not None:
                body.extend(_kept_lines(planner, candidates, classes, kept, names))
            last = {i: a for i, a in zip(candidates, names, strict=True)}  # the reference's dict keeps the last
            for opt in nodes:
                body.append(f"{const(opt)}.affordance = {last[opt.intention]}")
        elif kind == "retrieve":
            _, goal, used, own, candidates = check
            body.append(
                f"if PL.retrieve({const(goal)}, state, {const(used)}, {const(own)}) != {const(candidates)}: return False"
            )
        elif kind == "parts":
            _, goal, threshold, outcome = check
            body.append(
                f"if PL._parts_outcome(PL.parts({const(goal)}, state), {const(threshold)}) != {const(outcome)}:"
                " return False"
            )
        else:  # ("fail", goal, where): reported again once every outcome held
            fails.append(check[1:])
    for goal, where in fails:  # the hook read for each, as the reference reads it
        body.append(f"if PL.on_failure is not None: PL.on_failure({const(goal)}, {const(where)})")
    source = "def _replay(state):\n    B = state.beliefs\n" + "".join(f"    {line}\n" for line in body)
    return _build(source + "    return True\n", consts, "_replay")


def _kept_lines(planner: TaskPlanner, candidates, classes, kept, names) -> list[str]:
    """`planner._kept(candidates, affordances) == kept` as code, once the classes have
    held: which candidates run is then fixed, and so are the groups sharing controls
    and their order; only each group's winner is left to the affordances, found as
    `_best_per_control` finds it (the first of the highest)."""
    groups: dict[frozenset, list[int]] = {}
    for j, (runs, _partial) in enumerate(classes):
        if runs:
            groups.setdefault(planner.controls_of(candidates[j]), []).append(j)
    if len(groups) != len(kept):
        return ["return False"]  # (never recorded so: the reference's list differs)
    lines = []
    for members, winner in zip(groups.values(), kept, strict=True):
        wins = [t for t, j in enumerate(members) if candidates[j] == winner]
        if not wins:
            return ["return False"]
        if len(members) == 1:
            continue
        lines.append(f"m = {names[members[0]]}; w = 0")
        lines.extend(f"if {names[j]} > m: m = {names[j]}; w = {t}" for t, j in enumerate(members) if t)
        lines.append(f"if {' and '.join(f'w != {t}' for t in wins)}: return False")
    return lines
