"""Analytical learning of qualitative skills and affordance concepts (paper §4).

Invoked by the planners at a retrieval failure for a goal G on concept T (maybe
negated). The learner is a pipeline of small pure stages, one module each:

 1. target analysis (`target`): T's veracity through its :binds, its graded core and
    the attributes {A} the core reads (§4.2, steps 2-4);
 2. process retrieval (`retrieve`): the processes {P} whose :changes touch {A},
    unified with T's elements, their state and control attributes {B} (steps 5-6);
 3. control analysis (`analyse`): for each control in {P}, the sign that can raise
    T's core and the bound ?umax, decided on the gain expressions over the range
    the state can reach (steps 8-9, §4.4);
 4. the skill and 5. its affordance concept (`build`, §4.2 steps 7 and 10, §4.3).

`Learner` runs the stages, checks every learned form before adding it, and reports;
`output` turns what was learned into .pug text. No stage writes a file.
One skill per control: each affordance judges one control "in isolation" (§3.2) and
the planners combine them. The same (target, control role, sign) is never learned
twice (`skill_key`).
"""

from __future__ import annotations

import dataclasses

from pug import scope
from pug.beliefs import BeliefState, CPattern
from pug.learn import cache
from pug.learn.analyse import EPS, Analysis, Choice, choose, gain_now, prepare
from pug.learn.build import build, element_id, kept_elements, skill_name, unique
from pug.learn.chain import Chain, settle
from pug.learn.output import HEADER, learned_source, write_learned
from pug.learn.retrieve import Control, Retrieval, applicable, retrieve
from pug.learn.target import LearningFailure, Target, analyse_target, lookahead, reads_rest_point
from pug.memory import KnowledgeBase
from pug.state import Goal, goal_of
from pug.syntax import ast
from pug.syntax.printer import print_form

__all__ = [
    "HEADER",
    "Learner",
    "LearningFailure",
    "learned_source",
    "serving",
    "skill_key",
    "write_learned",
]

RETRY_AFTER = 20  # cycles before retrying a goal that could not be learned
MAX_AHEAD = 2  # steps of lookahead through a chain of processes (control -> rate -> level)


class Learner:
    def __init__(self, kb: KnowledgeBase, *, scenario: str = "", reporter=None, trace=None) -> None:
        self.kb = kb
        self.scenario = scenario
        self.reporter = reporter
        self.trace = trace
        self.failures: list[str] = []
        self._failed: dict[tuple, int] = {}
        self.keys: dict[tuple, str] = {}
        for skill in kb.skills.values():
            key = skill_key(skill)
            if key is not None:
                self.keys.setdefault(key, skill.name)

    # ------------------------------------------------------------ entry point
    def learn(self, goal: Goal, state: BeliefState, exclude: frozenset, where: str, cycle: int) -> bool:
        """Try to learn skills (and affordance concepts) for goal; True if any added."""
        attempt = (goal, exclude)
        if attempt in self._failed and cycle - self._failed[attempt] < RETRY_AFTER:
            return False
        try:
            forms = self.acquire(goal, state, exclude)
        except LearningFailure as exc:
            self._failed[attempt] = cycle
            message = str(exc)
            if message not in self.failures:
                self.failures.append(message)
                if self.trace:
                    self.trace.emit("learning-failure", cycle=cycle, goal=goal.text(), where=where, message=message)
                if self.reporter:
                    self.reporter.learning_failed(cycle, message)
            return False
        if not forms:
            self._failed[attempt] = cycle
            return False
        for skill, concept, functions in forms:
            provenance = f"learned by pug: scenario {self.scenario or '?'}, cycle {cycle}, goal {goal.text()} ({where})"
            skill = dataclasses.replace(skill, comment=provenance)
            concept = dataclasses.replace(concept, comment=provenance)
            for fn in functions:
                self.kb.learn(fn)
            self.kb.learn(concept)
            self.kb.learn(skill)
            for kind, form in (("concept", concept), ("skill", skill)):
                if self.trace:
                    # a concept's source carries the functions it introduced, so it reads alone
                    extra = [print_form(f) for f in functions] if kind == "concept" else []
                    self.trace.emit(
                        "learned",
                        cycle=cycle,
                        kind=kind,
                        name=form.name,
                        goal=goal.text(),
                        where=where,
                        source="\n\n".join([*extra, print_form(form)]),
                    )
                if self.reporter:
                    self.reporter.learned(cycle, kind, form.name, goal, where)
        return True

    # ------------------------------------------------------------ the pipeline
    def acquire(self, goal: Goal, state: BeliefState, exclude: frozenset) -> list[tuple]:
        """(skill, affordance concept, new functions) for each control worth a skill;
        where a chain's target is a sum over several chains, each chain's controls are
        judged on its own part (pug/learn/chain.py `Chain.parts`)."""
        target, retrieval, chain = self._analysed(goal)
        siblings = self._siblings(goal, state) - exclude  # excluded only as another chain's
        exclude = exclude | siblings
        if chain is None or not chain.parts:
            return self._acquired(goal, state, exclude, target, retrieval, chain, siblings)
        learned, failures, written = [], [], set()
        for part in chain.parts:
            try:
                found = self._acquired(goal, state, exclude, part.target, part.retrieval, part, siblings)
            except LearningFailure as exc:
                failures.append(str(exc))
                continue
            for skill, concept, functions in found:
                learned.append((skill, concept, tuple(f for f in functions if f.name not in written)))
                written.update(f.name for f in functions)
        if not learned and failures:
            raise LearningFailure("; ".join(failures))
        return learned

    def _acquired(
        self,
        goal,
        state,
        exclude,
        target: Target,
        retrieval: Retrieval,
        chain: Chain | None,
        siblings: frozenset = frozenset(),
    ) -> list[tuple]:
        controls = retrieval.controls()
        if not controls:
            raise LearningFailure(f"{goal.text()}: the processes that change it have no control attribute")
        here = _here(self.kb, target, retrieval, goal, state)
        if here is None or not here[0].instances:
            raise LearningFailure(f"{goal.text()}: its entities are not all perceived, so there is no state to analyse")
        retrieval, env = here
        controls = retrieval.controls()
        allowed = [c for c in controls if not _excluded(c, env, exclude)]
        above = None if allowed else self._above(goal, state)
        mine = _own_pull(self.kb, goal, controls, env) if above is not None else None
        own = mine[1] if mine is not None and _shut(mine[0], above, set(mine[1])) else {}
        if own:
            # only the skill this goal serves drives what its affordance reads (a pump
            # primed by its own strokes): a support may pull its control its way, which
            # only starts what that skill will do; the planner lets it serve while that
            # skill waits (TaskPlanner.subgoals)
            allowed = list(controls)
        if not allowed:
            # name each control's reason: set by the skill served, or another chain's own
            other = {c.attr for c in controls if _excluded(c, env, siblings)}
            set_above = sorted({c.attr for c in controls} - other)
            why = (
                "; its gate is open (the control acts on its target now), so a support pulling it anyway would "
                "run that skill against its own affordance"
                if mine is not None
                else ""
            )
            reasons = [f"{', '.join(set_above)}, already set by the skill this goal serves{why}"] if set_above else []
            if other:
                reasons.append(
                    f"{', '.join(sorted(other))}, which already serve{'s' if len(other) == 1 else ''} that skill's "
                    "target on a chain of its own, so it is no support (docs/learning.md section 3, case 7)"
                )
            raise LearningFailure(
                f"{goal.text()}: the processes that change it are driven by {'; and by '.join(reasons)}"
            )
        analysis = prepare(self.kb, target, retrieval, env)
        above = self._above(goal, state) if above is None else above
        choices, reasons, known = [], [], False
        for control in allowed:
            shape = kept_elements(target, retrieval, control)  # the skill's elements, as build keeps them
            role = _role(control.entity_var, target.head_ids, control.entity_type, shape)
            base = (target.name, target.negated, role, control.attr)
            signs = {s for s in (1.0, -1.0) if (*base, s) in self.keys}
            key = (env.get(control.entity_var), control.attr)
            barred = _fights(above, key)
            if key in own:
                barred.setdefault(-own[key], "it would pull the control of the skill it serves the other way")
            choice = choose(analysis, control, signs, barred, eager=chain is not None)
            if isinstance(choice, str):
                if choice == "already learned":
                    known = True
                else:
                    reasons.append(f"{control.entity_type} ^{control.attr}: {choice}")
                continue
            choices.append((base, chain.graded(analysis, choice) if chain is not None else choice))
        if not choices and not known:
            raise LearningFailure(f"{goal.text()}: no control can raise '{target.name}' ({'; '.join(reasons)})")
        # what the state calls for: the controls that help now; only when none does
        # (a closed gate, a turn still needed first) the ones that can help somewhere
        if any(c.helps_now for _b, c in choices):
            choices = [(b, c) for b, c in choices if c.helps_now]
        learned = []
        names = set(self.kb.skills) | set(self.kb.concepts)
        functions = target.functions
        for base, choice in choices:
            skill, concept = self._forms(target, retrieval, choice, names)
            self.keys[(*base, choice.gains.sign)] = skill.name
            learned.append((skill, concept, functions))
            functions = ()
        return learned

    def _analysed(self, goal: Goal) -> tuple[Target, Retrieval, Chain | None]:
        """Stages 1 and 2 for a goal: its target and the processes that change what it
        reads, judged at a chain's rest point, or looking further ahead through a chain
        when no control changes what it reads. They read only the knowledge (concepts,
        functions, processes, controls), so they are kept by it (`cache`), failures too."""
        outcome = _ANALYSED.get((self.kb.content_key(), goal), lambda: _or_failure(self._analyse, goal))
        if isinstance(outcome, LearningFailure):
            raise LearningFailure(str(outcome))
        return outcome

    def _analyse(self, goal: Goal) -> tuple[Target, Retrieval, Chain | None]:
        target = analyse_target(self.kb, goal)
        retrieval = retrieve(self.kb, target, goal.text())
        # a chain whose level a rate moves: judge the target where the level comes to rest
        chain = settle(self.kb, target, retrieval, goal.text())
        if chain is not None:
            target, retrieval = chain.target, chain.retrieval
        while not retrieval.controls() and target.ahead < MAX_AHEAD:
            # a chain: no control changes what the target reads, but drift may carry a
            # rate some control changes; look one step further ahead (docs/learning.md)
            drift: dict[str, list[ast.Expr]] = {}
            for inst in retrieval.instances:
                for var, delta in inst.increments:
                    drift.setdefault(var, []).append(delta)
            deeper = lookahead(target, retrieval.elements, drift, retrieval.taken)
            if deeper.reads == target.reads:
                break
            target, retrieval = deeper, retrieve(self.kb, deeper, goal.text())
        return target, retrieval, chain

    def _siblings(self, goal: Goal, state: BeliefState) -> frozenset:
        """When `goal` is the affordance of a skill whose target reads the levels of
        several chains (a drone's two axes), the controls of every chain of that target,
        as (entity id, attribute): another chain's control is no support, since it
        already serves the target itself with skills of its own. Split into parts, it
        could raise this affordance only through the (1 - V) both executed steps share,
        by moving its own axis off the goal; coupled in one term (a straight-line
        distance), by moving its axis for another skill's sake. Learned, such supports
        ran beside the skill they served and pulled their axis off the pad (drone,
        helipad: the cycle limit)."""
        for served in _served(self.kb, goal):
            try:
                _t, _r, chain = self._analysed(served)
            except LearningFailure:
                return frozenset()
            out = set()
            if chain is not None and chain.several:
                for part in chain.parts or (chain,):
                    here = _here(self.kb, part.target, part.retrieval, served, state)
                    if here is not None:
                        out.update((here[1].get(c.entity_var), c.attr) for c in part.retrieval.controls())
            return frozenset(out)
        return frozenset()

    def _above(self, goal: Goal, state: BeliefState) -> list[tuple[Goal, Analysis]]:
        """The goals the skills above `goal` serve, each analysed in the current state:
        when `goal` is the affordance (a :conditions concept) of a skill, that skill's
        target, then what that target serves in turn (a chain of supporting skills
        ends at the root goal)."""
        out: list[tuple[Goal, Analysis]] = []
        seen = {goal}
        for served in _served(self.kb, goal):
            if served in seen:
                break
            seen.add(served)
            try:
                target, retrieval, _chain = self._analysed(served)
            except LearningFailure:
                continue  # nothing changes what it reads: no step can lower it
            here = _here(self.kb, target, retrieval, served, state)
            if here is not None and here[0].instances:
                out.append((served, prepare(self.kb, target, *here)))
        return out

    def _forms(self, target: Target, retrieval: Retrieval, choice: Choice, names: set[str]):
        name = skill_name(choice, target, names)
        names.add(name)
        concept_name = unique(f"affords-{name}", names)
        names.add(concept_name)
        skill, concept = build(target, retrieval, choice, name, concept_name)
        _check(self.kb, target.functions, skill, concept)
        return skill, concept


_ANALYSED = cache.cache()


def _or_failure(stage, *args):
    """stage(*args), or the LearningFailure it raised (kept like a result)."""
    try:
        return stage(*args)
    except LearningFailure as exc:
        return exc


def _here(kb: KnowledgeBase, target: Target, retrieval: Retrieval, goal: Goal, state: BeliefState):
    """The retrieval restricted to what holds in the current state, and its bindings."""
    ident = goal.id if isinstance(goal.id, tuple) else (goal.id,)
    if len(ident) != len(target.head_ids):
        return None
    env0 = dict(zip(target.head_ids, ident, strict=True))
    return applicable(retrieval, target, env0, state, set(kb.concepts))


def serving(kb: KnowledgeBase, goal: Goal) -> tuple[ast.Skill, dict] | None:
    """The skill whose :conditions hold `goal`'s concept, and its bindings from
    `goal`'s ids; None when no skill's do."""
    for skill in kb.skills.values():
        for cond in skill.conditions:
            if isinstance(cond, ast.Pattern) and cond.type == goal.predicate and skill.target is not None:
                env = CPattern(ast.Pattern(cond.type, (ast.Slot("id", cond.get("id")),))).match({"id": goal.id}, {})
                if env is not None:
                    return skill, env
    return None


def _served(kb: KnowledgeBase, goal: Goal):
    """The chain of goals above `goal`: the target of the skill whose :conditions hold
    `goal`'s concept, instantiated with `goal`'s ids, then the goal above that one."""
    while (found := serving(kb, goal)) is not None:
        skill, env = found
        goal = goal_of(skill.target, env)
        yield goal


def _own_pull(kb: KnowledgeBase, goal: Goal, controls, env: dict) -> tuple[Goal, dict[tuple, float]] | None:
    """The target of the skill whose affordance `goal` is, and (entity id, attribute)
    -> that skill's sign for each control in `controls`, when every one is its own; else
    None. A support may pull them only where that skill's gate is shut (`_shut`). Not
    for a chain skill's affordance: it already judges the control at the level's rest
    point, and a step of its own control only moves that horizon (docs/learning.md,
    case 1)."""
    served = serving(kb, goal)
    concept = kb.concepts.get(goal.predicate)
    if served is None or concept is None or reads_rest_point(kb, concept):
        return None
    skill, senv = served
    pulls = {}
    for c in skill.control:
        ident, value = c.get("id"), next((s.value for s in c.slots if s.attr != "id"), None)
        ident = senv.get(ident.name) if isinstance(ident, ast.Var) else getattr(ident, "name", ident)
        attr = next((s.attr for s in c.slots if s.attr != "id"), None)
        if isinstance(value, ast.Sym) and value.name in ("+", "-"):
            pulls[(ident, attr)] = 1.0 if value.name == "+" else -1.0
    keys = {(env.get(c.entity_var), c.attr) for c in controls}
    if not keys or not keys <= set(pulls):
        return None
    return goal_of(skill.target, senv), {k: pulls[k] for k in keys}


def _shut(served: Goal, above: list[tuple[Goal, Analysis]], keys: set[tuple]) -> bool:
    """Whether the controls `keys` change nothing of the core of `served` (the target
    of the skill they belong to) in the current state, for either sign: a gate that is
    shut (a pump not yet primed delivers nothing however hard it is worked), so a step
    of them can only start what that skill will do. Not where they act on it but the
    step does not help (a car rolling back, its engine weaker than the slope): pulling
    them anyway would be that skill run against its own affordance's verdict (§3.2;
    tests/test_gym.py's mountain car; docs/learning.md, case 1)."""
    analysis = next((a for g, a in above if g == served), None)
    if analysis is None:
        return False  # nothing to judge it on
    mine = [c for c in analysis.retrieval.controls() if (analysis.env.get(c.entity_var), c.attr) in keys]
    steps = [gain_now(analysis, c, sign) for c in mine for sign in (1.0, -1.0)]
    return bool(mine) and all(g is not None and abs(g) <= EPS for g in steps)


def _fights(above: list[tuple[Goal, Analysis]], key: tuple) -> dict[float, str]:
    """sign -> why a supporting step of the control `key` (entity id, attribute) may not
    be learned: it lowers, in the current state, the core of a goal it would serve
    (§3.3: a supporting skill runs beside the skill it serves, so it must not undo
    what that skill is for; docs/learning.md §2)."""
    barred: dict[float, str] = {}
    for served, analysis in above:
        env = analysis.env
        for control in analysis.retrieval.controls():
            if (env.get(control.entity_var), control.attr) != key:
                continue
            for sign in (1.0, -1.0):
                gain = gain_now(analysis, control, sign)
                if sign not in barred and gain is not None and gain < -EPS:
                    barred[sign] = (
                        f"{'+' if sign > 0 else '-'} would raise it, but it lowers {served.text()}, which "
                        f"the skill it would support is for, by {-gain:.3g} a step (a supporting skill "
                        "must not fight what it supports)"
                    )
    return barred


def _excluded(control: Control, env: dict, exclude: frozenset) -> bool:
    """Controls the skill served already sets: (entity id, attribute) pairs."""
    return (env.get(control.entity_var), control.attr) in exclude


def _role(entity_var: str | None, head_ids, entity_type: str, elements) -> object:
    """Which entity a control belongs to, relative to the target: a position in the
    target's ^id, else its type and its links to the target's ids (the pump whose
    ^from is the tank is not the pump whose ^to is) and its constants (^side left);
    with the shape of the skill's other elements (a room that is a wall's ^and is not
    one that is its ^between: the two skills apply to different rooms)."""
    kinds = {element_id(p): p.type for p in elements}

    def links(p) -> tuple:
        out = set()
        for s in p.slots:
            if s.attr == "id":
                continue
            # (attribute, what it names) as strings, so that any two shapes compare
            if isinstance(s.value, ast.Var) and s.value.name in head_ids:
                out.add((s.attr, "id", str(head_ids.index(s.value.name))))
            elif isinstance(s.value, ast.Var) and s.value.name in kinds:
                out.add((s.attr, "element", kinds[s.value.name]))
            elif isinstance(s.value, (ast.Sym, ast.Num, ast.Str)):
                out.add((s.attr, "constant", str(s.value)))  # the left wiper is not the right one
        return tuple(sorted(out))

    others = tuple(
        sorted((p.type, links(p)) for p in elements if element_id(p) not in head_ids and element_id(p) != entity_var)
    )
    if entity_var in head_ids:
        return (head_ids.index(entity_var), others)
    mine = next((p for p in elements if p.type == entity_type and element_id(p) == entity_var), None)
    return (entity_type, links(mine) if mine is not None else (), others)


def skill_key(skill: ast.Skill) -> tuple | None:
    """(target, negated, control role, control attribute, sign) of a one-control
    qualitative skill: the identity under which learning never duplicates."""
    if skill.target is None or len(skill.control) != 1:
        return None
    pattern = skill.control[0]
    slots = [s for s in pattern.slots if s.attr != "id"]
    if len(slots) != 1 or not isinstance(slots[0].value, ast.Sym) or slots[0].value.name not in ("+", "-"):
        return None
    negated = isinstance(skill.target, ast.Not)
    tp = skill.target.pattern if negated else skill.target
    head_ids = scope.id_vars(tp.get("id"))
    ent = pattern.get("id")
    role = _role(ent.name if isinstance(ent, ast.Var) else None, head_ids, pattern.type, skill.elements)
    return (tp.type, negated, role, slots[0].attr, 1.0 if slots[0].value.name == "+" else -1.0)


def _check(kb: KnowledgeBase, functions, skill: ast.Skill, concept: ast.Concept) -> None:
    """Every learned form passes `pug check` before it is added (a bug here must never
    reach a user's file)."""
    from pug.check import Checker

    trial = kb.fork()
    for form in (*(f for f in functions if f.name not in kb.functions), concept, skill):
        trial.add(form)
    errors = Checker(trial, [ast.Module("<learned>", (*functions, concept, skill))]).run()
    if errors:
        raise LearningFailure(f"internal: a learned form fails checking: {errors[0].message}")
