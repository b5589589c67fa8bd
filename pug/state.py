"""State processing (paper §2.2, §3.1): intentions, control values, process predictions.

An *intention* is a skill instantiated on entities. Its control value for attribute C
(declared with maximum M) is, for a qualitative sign S, S x M x (1 - V) where V is the
veracity of the intention's target belief; for a PUG/U numeric control (Table 1 (b))
it is the expression's value with $MISMATCH = 1 - V (the error signal). Values for one
attribute add up over intentions and are clamped to [-M, M].

Processes predict the next state: each matched process gives increments, increments
to one attribute add up, and x' = x + sum of increments.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from pug import scope
from pug.beliefs import (
    BeliefState,
    CCondition,
    CPattern,
    Inference,
    Percepts,
    _ground,
    bind_all,
    instantiate,
    match_conditions,
    match_elements,
)
from pug.errors import PugError
from pug.expr import Compiled, compile_expr
from pug.joins import GeneratedCodeError
from pug.memory import KnowledgeBase
from pug.syntax import ast

Controls = dict[tuple[object, str], float]  # (entity id, attribute) -> value


@dataclass(frozen=True, slots=True)
class Goal:
    """A desired belief: ``(robot-at ^id (R1 O1))`` or its negation."""

    predicate: str
    id: object
    negated: bool = False
    _hash: int = field(init=False, repr=False, compare=False, default=0)

    def __post_init__(self) -> None:  # planners key dicts by goals: hash once
        object.__setattr__(self, "_hash", hash((self.predicate, self.id, self.negated)))

    def __hash__(self) -> int:
        return self._hash

    def text(self) -> str:
        from pug.beliefs import belief_text

        inner = belief_text(self.predicate, self.id)
        return f"(not {inner})" if self.negated else inner

    def veracity(self, state: BeliefState) -> float:
        v = state.veracity(self.predicate, self.id)
        return 1.0 - v if self.negated else v


def goal_of(condition: ast.Condition, env: dict | None = None) -> Goal:
    negated = isinstance(condition, ast.Not)
    pattern = condition.pattern if negated else condition
    return Goal(pattern.type, instantiate(pattern.get("id"), env or {}), negated)


@dataclass(frozen=True, slots=True)
class Intention:
    skill: str
    args: tuple
    env: tuple  # bindings as sorted (name, value) pairs, so intentions hash and compare
    target: Goal
    _hash: int = field(init=False, repr=False, compare=False, default=0)

    def __post_init__(self) -> None:  # planners and caches key dicts by intentions: hash once
        object.__setattr__(self, "_hash", hash((self.skill, self.args, self.env, self.target)))

    def __hash__(self) -> int:
        return self._hash

    def text(self) -> str:
        return "(" + " ".join([self.skill, *map(str, self.args)]) + ")"

    def bindings(self) -> dict:
        return dict(self.env)


class CControl:
    """One controlled attribute of one `:control` pattern (a pattern may set several)."""

    __slots__ = ("entity", "entity_type", "attr", "sign", "expr", "max")

    def __init__(self, pattern: ast.Pattern, slot: ast.Slot, kb: KnowledgeBase, library) -> None:
        self.entity_type = pattern.type
        self.entity = pattern.get("id")
        self.attr = slot.attr
        self.sign = 0.0
        self.expr: Compiled | None = None
        if isinstance(slot.value, ast.Sym) and slot.value.name in ("+", "-"):
            self.sign = 1.0 if slot.value.name == "+" else -1.0
        else:
            self.expr = compile_expr(slot.value, library)
        bound = kb.control_max(self.entity_type, self.attr)
        self.max = bound if bound is not None else float("inf")

    @classmethod
    def of(cls, pattern: ast.Pattern, kb: KnowledgeBase, library) -> list[CControl]:
        return [cls(pattern, slot, kb, library) for slot in pattern.slots if slot.attr != "id"]

    def value(self, env: dict, target_veracity: float) -> float:
        if self.expr is None:
            return self.sign * self.max * (1.0 - target_veracity)
        v = self.expr({**env, "$MISMATCH": 1.0 - target_veracity})
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise PugError(self.expr.expr.span, f"control value must be a number, got {v!r}")
        return float(v)


class CSkill:
    def __init__(self, skill: ast.Skill, kb: KnowledgeBase, inference: Inference) -> None:
        names = set(kb.concepts)
        self.skill = skill
        self.name = skill.name
        self.head_args = skill.head.args
        self.elements = tuple(CPattern(p) for p in skill.elements)
        self.conditions = tuple(CCondition(c, names) for c in skill.conditions)
        self.binds = tuple((b.var, compile_expr(b.expr, inference.library)) for b in skill.binds)
        self.controls = tuple(c for p in skill.control for c in CControl.of(p, kb, inference.library))
        self.target = skill.target
        self.control_attrs = frozenset(c.attr for c in self.controls)
        self.drives_an_attr_twice = len(self.control_attrs) < len(self.controls)  # its own pulls may cancel
        self.needs_condition_bindings = _condition_only_vars(skill) & _control_inputs(skill) != set()
        pattern = skill.target.pattern if isinstance(skill.target, ast.Not) else skill.target
        # matches a goal's ^id against the target's, binding the head's variables
        self.target_id = CPattern(ast.Pattern(pattern.type, tuple(s for s in pattern.slots if s.attr == "id")))
        self._lookups: dict[Intention, tuple | None] = {}
        self._controls: dict[Intention, tuple | None] = {}
        # the attributes :elements name: when none is dynamic, the instances depend only
        # on the entities' layout, so they are worked out once per layout
        self._element_attrs = frozenset(slot.attr for p in skill.elements for slot in p.slots)
        self._instances: dict[Goal | None, list[Intention]] = {}
        self._instances_layer: object = None

    def instances(self, state: BeliefState, goal: Goal | None = None) -> list[Intention]:
        """Intentions of this skill, restricted to those whose target is `goal`."""
        layer = state.layer
        if not self.layout_only(layer):
            return self._match_instances(state, goal)
        if layer is not self._instances_layer:
            self._instances, self._instances_layer = {}, layer
        out = self._instances.get(goal)
        if out is None:
            out = self._instances[goal] = self._match_instances(state, goal)
        return list(out)

    def layout_only(self, layer) -> bool:
        """Whether this skill's instances depend only on the entities' layout (its
        :elements name no dynamic attribute)."""
        return layer is not None and self._element_attrs.isdisjoint(layer.dynamic)

    def _match_instances(self, state: BeliefState, goal: Goal | None) -> list[Intention]:
        env0: dict | None = {}
        if goal is not None:
            env0 = self.target_id.match({"id": goal.id}, {})
            if env0 is None:
                return []
        out = []
        seen = set()
        for env in match_elements(self.elements, state.percepts, env0):
            args = tuple(instantiate(a, env) for a in self.head_args)
            if args in seen:
                continue
            seen.add(args)
            target = goal_of(self.target, env)
            out.append(Intention(self.name, args, tuple(sorted(env.items(), key=lambda kv: kv[0])), target))
        return out

    def lookups(self, intention: Intention) -> tuple | None:
        """When every condition is a concept tested on its ^id alone, fully bound by the
        intention: ((predicate, id, negated), ...), so the affordance is a few table
        look-ups; else None (the matcher decides). Worked out once per intention."""
        plan = self._lookups.get(intention, False)
        if plan is False:
            plan = []
            env = intention.bindings()
            for c in self.conditions:
                ident = c.pattern.instantiate_id(env)
                if not c.is_concept or len(c.pattern.tests) != 1 or c.pattern.tests[0][0] != "id" or not _ground(ident):
                    plan = None
                    break
                plan.append((c.pattern.type, ident, c.negated))
            plan = tuple(plan) if plan is not None else None
            self._lookups[intention] = plan
        return plan

    def affordance(self, intention: Intention, state: BeliefState) -> float:
        """Veracity of the skill's conditions (its affordance) for this intention."""
        plan = self.lookups(intention)
        if plan is not None:  # the conjunction rule, read off the tables
            beliefs = state.beliefs
            v = 1.0
            for predicate, ident, negated in plan:
                table = beliefs.get(predicate)
                b = table.get(ident) if table else None
                if negated:
                    w = 1.0 - b.veracity if b is not None else 1.0
                elif b is None:
                    return 0.0
                else:
                    w = b.veracity
                if w < v:
                    v = w
            return v if v > 0.0 else 0.0
        best = 0.0
        for _env, v in match_conditions(self.conditions, state, intention.bindings()):
            best = max(best, v)
            if best >= 1.0:
                break
        return best

    def fixed_controls(self, intention: Intention) -> tuple | None:
        """When every control is a qualitative sign on an entity the intention names and
        nothing is bound by :binds or :conditions: ((id, attr, S x M), ...); else None."""
        plan = self._controls.get(intention, False)
        if plan is False:
            plan = None
            if not self.needs_condition_bindings and not self.binds and all(c.expr is None for c in self.controls):
                env = intention.bindings()
                plan = tuple((instantiate(c.entity, env), c.attr, c.sign * c.max) for c in self.controls)
            self._controls[intention] = plan
        return plan

    def control_values(self, intention: Intention, state: BeliefState) -> Iterable[tuple[object, str, float]]:
        plan = self.fixed_controls(intention)
        if plan is not None:
            miss = 1.0 - intention.target.veracity(state)
            return [(ident, attr, k * miss) for ident, attr, k in plan]
        return list(self._control_values(intention, state))

    def _control_values(self, intention: Intention, state: BeliefState) -> Iterable[tuple[object, str, float]]:
        env = intention.bindings()
        if self.needs_condition_bindings:
            # variables bound only by :conditions (the best-matching derivation)
            best = max(match_conditions(self.conditions, state, env), key=lambda m: m[1], default=None)
            if best is not None:
                env = best[0]
        env = bind_all(self.binds, env)
        v = intention.target.veracity(state)
        for c in self.controls:
            yield instantiate(c.entity, env), c.attr, c.value(env, v)


def _condition_only_vars(skill: ast.Skill) -> set[str]:
    """Variables only :conditions bind (not :elements, nor any slot of the :target)."""
    by_conditions = {var for var, by in scope.bound_by(skill).items() if by == scope.CONDITIONS}
    if skill.target is None:
        return by_conditions
    return by_conditions - set(scope.pattern_vars(scope.condition_pattern(skill.target)))


def _control_inputs(skill: ast.Skill) -> set[str]:
    out = set()
    for b in skill.binds:
        out |= scope.free_vars(b.expr)
    for p in skill.control:
        for slot in p.slots:
            out |= set(scope.id_vars(slot.value)) if slot.attr == "id" else scope.free_vars(slot.value)
    return out


class CProcess:
    def __init__(self, process: ast.Process, kb: KnowledgeBase, inference: Inference) -> None:
        names = set(kb.concepts)
        self.process = process
        self.elements = tuple(CPattern(p) for p in process.elements)
        self.conditions = tuple(CCondition(c, names) for c in process.conditions)
        self.binds = tuple((b.var, compile_expr(b.expr, inference.library)) for b in process.binds)
        self.changes = tuple(
            (p.get("id"), slot.attr, compile_expr(slot.value, inference.library))
            for p in process.changes
            for slot in p.slots
            if slot.attr != "id"
        )

    def increments(self, state: BeliefState, out: dict) -> None:
        """The reference path: each element match, with its first condition match,
        its increments weighed by that match's conditions (a breaker closed halfway
        lets half the current through; a belief of veracity 0 lets none), as the
        learner's ?next weighs a process's own term (docs/semantics.md §4)."""
        for env in match_elements(self.elements, state.percepts, {}):
            for env2, v in match_conditions(self.conditions, state, env):
                env3 = bind_all(self.binds, env2)
                for ident, attr, fn in self.changes:
                    key = (instantiate(ident, env3), attr)
                    delta = fn(env3) * v if self.conditions else fn(env3)
                    out[key] = out.get(key, 0.0) + delta
                break


class StateProcessor:
    """The compiled skills and processes of a knowledge base."""

    def __init__(self, kb: KnowledgeBase, inference: Inference | None = None) -> None:
        self.kb = kb
        self.inference = inference if inference is not None else Inference(kb)
        self.version = kb.version
        self.skills = {name: CSkill(s, kb, self.inference) for name, s in kb.skills.items()}
        self.processes = [CProcess(p, kb, self.inference) for p in kb.processes.values()]
        self.limits = {attr: c.max for (_, attr), c in kb.controls.items()}

    def controls(self, intentions: Iterable[Intention], state: BeliefState) -> Controls:
        """Summed and clamped control values of a set of intentions."""
        out: Controls = {}
        for intention in intentions:
            for ident, attr, value in self.skills[intention.skill].control_values(intention, state):
                key = (ident, attr)
                out[key] = out.get(key, 0.0) + value
        for (ident, attr), value in out.items():
            m = self.limits.get(attr)
            if m is not None:
                out[(ident, attr)] = max(-m, min(m, value))
        return out

    def predict(self, state: BeliefState) -> dict[tuple[object, str], float]:
        """Summed increments of all processes in this state, by the code specialised to
        its layout (`pug.joins.Layer`)."""
        inference = self.inference
        layer = state.layer if state.layer is not None and state.layer.owner is inference else inference.last_layer
        out = self._predict(layer, state) if layer is not None else None
        if out is None:  # another layout: build (or find) its code
            out = self._predict(inference.layer_for(state.percepts), state)
            if out is None:
                raise GeneratedCodeError("specialised code rejects the layout it was built for")
        return out

    def _predict(self, layer, state: BeliefState):
        try:
            return layer.predict(state.percepts, state.beliefs)
        except Exception as exc:
            self.predict_reference(state)  # a user's fault: raised where it is
            raise GeneratedCodeError(f"specialised processes failed where the reference did not: {exc!r}") from exc

    def predict_reference(self, state: BeliefState) -> dict[tuple[object, str], float]:
        """The generic matcher's increments: the reference for the specialised code."""
        out: dict[tuple[object, str], float] = {}
        for p in self.processes:
            p.increments(state, out)
        return out


def with_controls(percepts: Percepts, controls: Controls, control_attrs: Iterable[str]) -> Percepts:
    """Percepts with every control attribute set: commanded values, others zero. Rows
    with nothing to set are shared, not copied (percept rows are never changed in place)."""
    attrs = control_attrs if isinstance(control_attrs, (set, frozenset)) else set(control_attrs)
    by_id: dict[object, list[tuple[str, float]]] = {}
    for (ident, attr), v in controls.items():
        by_id.setdefault(ident, []).append((attr, v))
    out: Percepts = {}
    for etype, entities in percepts.items():
        rows = []
        for e in entities:
            commanded = by_id.get(e.get("id"))
            if commanded is not None or not attrs.isdisjoint(e):
                e = dict(e)
                for a in attrs:
                    if a in e:
                        e[a] = 0.0
                for attr, v in commanded or ():
                    e[attr] = v
            rows.append(e)
        out[etype] = rows
    return out


def apply_increments(percepts: Percepts, increments: dict[tuple[object, str], float]) -> Percepts:
    """The next state: x' = x + summed increment, for every changed attribute."""
    by_id: dict[object, dict[str, float]] = {}
    for (ident, attr), d in increments.items():
        by_id.setdefault(ident, {})[attr] = d
    out: Percepts = {}
    for etype, entities in percepts.items():
        rows = []
        for e in entities:
            changes = by_id.get(e.get("id"))
            if changes:
                e = dict(e)
                for attr, d in changes.items():
                    if attr in e:
                        e[attr] = e[attr] + d
            rows.append(e)
        out[etype] = rows
    return out
