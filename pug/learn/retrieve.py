"""Stage 2 of learning, process retrieval (paper §4.2, steps 5-6; §4.5).

Every process whose :changes touch an attribute the target's core reads is
*unified* with the target's elements, giving one `Instance` per way it applies: the
changed entity is the target's element with that ^id; another process entity is the
target's element with the same ^id variable, the element named by a link attribute
(``(heater ^id ?h ^room ?r)`` next to the room ``?r``), or the only element of its
type when their links agree; any other entity becomes an extra element. Ids are
unified before anything else, so neither the order of the process's :elements nor
the target's changes the result.
Controls are keyed by (entity variable, attribute): two entities of one type keep
their own controls. Pure: it returns the merged elements and the instances.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pug import algebra
from pug.learn.target import LearningFailure, Target, conditions_weight, fresh
from pug.memory import KnowledgeBase
from pug.syntax import ast


@dataclass(frozen=True, slots=True)
class Control:
    """A control attribute of one entity of the merged elements."""

    entity_type: str
    attr: str
    entity_var: str
    max: float


@dataclass(frozen=True, slots=True)
class Instance:
    """One process applied to the target's elements, in the target's variables."""

    process: str
    increments: tuple[tuple[str, ast.Expr], ...]  # variable the core reads -> increment
    controls: tuple[tuple[str, Control], ...]  # control variable in the increments -> control
    conditions: tuple[ast.Condition, ...]
    uses: tuple[int, ...] = ()  # the merged elements this unification stands on
    # a controlled process's graded :conditions as one veracity over the merged
    # elements: the world weighs its increments by it, so ?next does (docs/learning.md)
    weight: ast.Expr | None = None

    def drives(self, control: Control) -> bool:
        return any(c == control for _v, c in self.controls)


@dataclass(frozen=True, slots=True)
class Retrieval:
    elements: tuple[ast.Pattern, ...]  # the target's elements and the extra ones, with added slots
    instances: tuple[Instance, ...]
    taken: frozenset[str]
    # drift alternatives the learning state lacks, each as the one element linking it to
    # the kept ones: the skill applies only where they are absent (`applicable`)
    absent: tuple[ast.Pattern, ...] = ()

    def controls(self) -> list[Control]:
        out: list[Control] = []
        for inst in self.instances:
            for _v, c in inst.controls:
                if c not in out:
                    out.append(c)
        return out


class _Elements:
    """The merged elements while unifying: type and ordered attribute -> value."""

    def __init__(self, patterns: tuple[ast.Pattern, ...], taken: set[str]) -> None:
        self.items: list[tuple[str, dict[str, ast.Value]]] = [
            (p.type, {s.attr: s.value for s in p.slots}) for p in patterns
        ]
        self.taken = taken
        self.own = len(patterns)  # the target's own elements come first

    def id_var(self, i: int) -> str | None:
        v = self.items[i][1].get("id")
        return v.name if isinstance(v, ast.Var) else None

    def fresh(self, base: str) -> str:
        return fresh(base, self.taken)

    def patterns(self) -> tuple[ast.Pattern, ...]:
        return tuple(ast.Pattern(t, tuple(ast.Slot(a, v) for a, v in slots.items())) for t, slots in self.items)


def retrieve(kb: KnowledgeBase, target: Target, goal_text: str) -> Retrieval:
    elements = _Elements(target.elements, set(target.taken))
    read_at = target.read_at()
    instances: list[Instance] = []
    for process in kb.processes.values():
        for change in process.changes:
            ent = change.get("id")
            if not isinstance(ent, ast.Var):
                continue
            for i, (etype, _slots) in enumerate(list(elements.items)):
                if etype != change.type or not any((i, s.attr) in read_at for s in change.slots if s.attr != "id"):
                    continue
                inst = _unify(kb, process, ent.name, i, elements, read_at)
                if inst is not None and inst not in instances:
                    instances.append(inst)
    if not instances:
        attrs = ", ".join(sorted({f"^{attr} of {target.elements[i].type}" for _v, i, attr in target.reads}))
        raise LearningFailure(f"{goal_text}: no process changes {attrs} (read by '{target.name}')")
    instances = [_weighed(kb, inst, elements) for inst in instances]
    return Retrieval(elements.patterns(), tuple(instances), frozenset(elements.taken))


def _weighed(kb: KnowledgeBase, inst: Instance, elements: _Elements) -> Instance:
    """The instance of a process a control drives with its :conditions' veracity as
    its weight, the elements gaining the slots it reads (the lid's ^prop). A drift
    process's term is in or out as its conditions hold when learning (docs/learning.md)."""
    if not inst.controls or not inst.conditions:
        return inst
    weight = conditions_weight(kb, inst.conditions, elements.items, elements.taken)
    return inst if weight is None else dataclasses.replace(inst, weight=weight)


def _unify(
    kb: KnowledgeBase,
    process: ast.Process,
    changed_var: str,
    index: int,
    elements: _Elements,
    read_at: dict[tuple[int, str], str],
) -> Instance | None:
    """The process in the merged elements' variables, with `changed_var` on element
    `index`; None when a constant in the process contradicts the element."""
    by_type: dict[str, list[int]] = {}
    for i, (etype, _s) in enumerate(elements.items):
        by_type.setdefault(etype, []).append(i)
    # 1. ids: the changed entity, shared id variables, links, the only element of a type
    where: dict[int, int] = {}  # process pattern index -> element index
    patterns = process.elements
    ids = [p.get("id").name if isinstance(p.get("id"), ast.Var) else None for p in patterns]
    for k, name in enumerate(ids):
        if name == changed_var:
            where[k] = index
    changed = True
    while changed:
        changed = False
        for k in range(len(patterns)):
            if k in where or ids[k] is None:
                continue
            j = _linked(patterns, ids, k, where, elements)
            if j is not None:
                where[k] = j
                changed = True
    for k, p in enumerate(patterns):
        if k in where:
            continue
        same = [j for j in by_type.get(p.type, []) if j < elements.own]  # never another unification's extra
        if (
            len(same) == 1
            and same[0] != index
            and same[0] not in where.values()
            and _links_agree(p, same[0], patterns, ids, where, elements)
        ):
            where[k] = same[0]
    for k, p in enumerate(patterns):
        if k not in where:
            elements.items.append((p.type, {}))
            where[k] = len(elements.items) - 1
            by_type.setdefault(p.type, []).append(where[k])
    # 2. every slot, ids first so that links resolve to the elements' id variables
    names: dict[str, ast.Expr] = {}
    for k in range(len(patterns)):
        j = where[k]
        slots = elements.items[j][1]
        if ids[k] is not None and ids[k] not in names:
            mine = slots.get("id")
            if not isinstance(mine, ast.Var):
                mine = ast.Var(elements.fresh(ids[k]))
                slots["id"] = mine
            names[ids[k]] = mine
    controls: dict[str, Control] = {}
    for k, p in enumerate(patterns):
        j = where[k]
        etype, slots = elements.items[j]
        for slot in p.slots:
            if slot.attr == "id":
                continue
            value = slot.value
            bound = kb.control_max(p.type, slot.attr)
            if bound is not None and isinstance(value, ast.Var):
                controls[value.name] = Control(p.type, slot.attr, slots["id"].name, bound)
                continue
            mine = slots.get(slot.attr)
            if isinstance(value, ast.Var):
                if value.name in names:
                    if mine is None:
                        slots[slot.attr] = names[value.name]  # a link, kept in the elements
                    elif mine != names[value.name] and value.name in ids:
                        return None  # the element links elsewhere: not this unification
                    continue
                if mine is None:
                    mine = ast.Var(elements.fresh(value.name))
                    slots[slot.attr] = mine
                names[value.name] = mine
            elif isinstance(value, (ast.Num, ast.Sym, ast.Str)):
                if mine is None:
                    slots[slot.attr] = value
                elif isinstance(mine, (ast.Num, ast.Sym, ast.Str)) and mine != value:
                    return None  # the process never applies to this kind of entity
    defs = algebra.bind_defs(process.binds, names)
    increments: dict[str, ast.Expr] = {}
    for change in process.changes:
        ent = change.get("id")
        target_id = defs.get(ent.name) if isinstance(ent, ast.Var) else None
        for j, (etype, _slots) in enumerate(elements.items):
            if etype != change.type or not isinstance(target_id, ast.Var) or elements.id_var(j) != target_id.name:
                continue
            for slot in change.slots:
                if slot.attr == "id" or (j, slot.attr) not in read_at:
                    continue
                var = read_at[(j, slot.attr)]
                delta = algebra.substitute(slot.value, defs)
                increments[var] = ast.Call("+", (increments[var], delta)) if var in increments else delta
    if not increments:
        return None
    renames = {k: v.name for k, v in names.items() if isinstance(v, ast.Var)}
    return Instance(
        process=process.name,
        increments=tuple(sorted(increments.items())),
        controls=tuple(sorted(controls.items())),
        conditions=tuple(algebra.rename_condition(c, renames) for c in process.conditions),
        uses=tuple(sorted(set(where.values()))),
    )


def applicable(
    retrieval: Retrieval, target: Target, env0: dict, state, concepts: set[str]
) -> tuple[Retrieval, dict] | None:
    """The instances that hold in the current state, with the bindings of the elements
    they stand on. Unifications are alternatives when they differ in links: a pump
    whose ^from is the goal's tank, or one whose ^to is; only what the state has is
    kept (the learned skill keeps the link, so it generalises to every such pump).
    A process driven by no control (drift) whose :conditions do not hold now adds no
    term: a draught through a shut window does not cool the kettle.
    A drift alternative the state lacks (a pipe whose ^b is the goal's tank, where the
    tank is only a pipe's ^a) is returned in `absent`: the skill learned here sums no
    term for it, so it must not apply where it exists (docs/learning.md, case 5)."""
    from pug.beliefs import CCondition, CPattern, match_conditions, match_elements

    percepts = state.percepts

    own = list(range(len(target.elements)))

    def match(indices: list[int]) -> dict | None:
        # of several matches (two belts feeding one station) the one first by its
        # bindings, not by the order of the percepts: the learned bound is then the
        # same whatever order the scenario lists its entities in
        patterns = tuple(CPattern(retrieval.elements[i]) for i in indices)
        found = match_elements(patterns, percepts, env0)
        return min(found, key=lambda e: sorted((k, str(v)) for k, v in e.items()), default=None)

    needed = list(own)
    env = match(needed)
    if env is None:
        return None
    kept: list[Instance] = []
    missing: list[Instance] = []
    for inst in retrieval.instances:
        trial = needed + [i for i in inst.uses if i not in needed]
        found = match(trial)
        if found is None and not inst.controls:
            missing.append(inst)
        if found is not None and not inst.controls and inst.conditions:
            conds = tuple(CCondition(c, concepts) for c in inst.conditions)
            if not any(v > 0.0 for _e, v in match_conditions(conds, state, found)):
                continue
        if found is not None:
            needed, env = trial, found
            kept.append(inst)
    order = [i for i in range(len(retrieval.elements)) if i in needed]
    where = {old: new for new, old in enumerate(order)}  # `uses` index the restricted elements
    elements = tuple(retrieval.elements[i] for i in order)
    kept = [dataclasses.replace(inst, uses=tuple(sorted(where[i] for i in inst.uses))) for inst in kept]
    absent: list[ast.Pattern] = []
    for inst in missing:
        p = _absent(retrieval.elements, [i for i in inst.uses if i not in needed], elements)
        if p is not None and p not in absent:
            absent.append(p)
    return Retrieval(elements, tuple(kept), retrieval.taken, tuple(absent)), env


def _absent(merged: tuple[ast.Pattern, ...], lacking: list[int], kept: tuple[ast.Pattern, ...]) -> ast.Pattern | None:
    """The element of a missing alternative that links it to the kept elements, with
    only its constants and those links: ``(pipe ^b ?t)``. Its own id and its links to
    other missing elements are left free (a `(not ...)` does not bind them), so its
    absence says the alternative cannot apply. None when no missing element is linked
    to a kept one by a slot of its own (the alternative is then not this skill's)."""
    ids = {v.name for p in kept for v in [p.get("id")] if isinstance(v, ast.Var)}
    linked = []
    for i in lacking:
        p = merged[i]
        slots = tuple(
            s
            for s in p.slots
            if s.attr != "id"
            and (
                isinstance(s.value, (ast.Num, ast.Sym, ast.Str))
                or (isinstance(s.value, ast.Var) and s.value.name in ids)
            )
        )
        if any(isinstance(s.value, ast.Var) for s in slots):
            linked.append(ast.Pattern(p.type, slots))
    # one linked element says it all; several would need their conjunction negated
    return linked[0] if len(linked) == 1 else None


def _links_agree(p: ast.Pattern, j: int, patterns, ids, where: dict[int, int], elements: _Elements) -> bool:
    """Whether element j can be pattern p: no link of p to an entity already placed
    contradicts a link j already has (the belt into the goal's station is not the belt
    into its source, though both are the only belt among the target's elements)."""
    mine = elements.items[j][1]
    for slot in p.slots:
        if slot.attr == "id" or not isinstance(slot.value, ast.Var):
            continue
        have = mine.get(slot.attr)
        for k2, j2 in where.items():
            if ids[k2] == slot.value.name and isinstance(have, ast.Var) and have.name != elements.id_var(j2):
                return False
    return True


def _linked(patterns, ids, k: int, where: dict[int, int], elements: _Elements) -> int | None:
    """The element pattern k must be, by a link attribute shared with a unified one:
    the target's own elements or this unification's, never another one's extra (the
    right wiper is not the left one because both name the screen)."""
    me = ids[k]

    def mine_ok(j: int) -> bool:
        return j < elements.own or j in where.values()

    for k2, j2 in where.items():
        other = elements.items[j2][1]
        # the unified pattern links to me: (room ^id ?r) ... (heater ^room ?r) is k2's slot
        for slot in patterns[k2].slots:
            if slot.attr != "id" and isinstance(slot.value, ast.Var) and slot.value.name == me:
                mine = other.get(slot.attr)
                if isinstance(mine, ast.Var):
                    for j, (etype, slots) in enumerate(elements.items):
                        v = slots.get("id")
                        if etype == patterns[k].type and isinstance(v, ast.Var) and v.name == mine.name and mine_ok(j):
                            return j
        # I link to the unified pattern: my slot holds its id variable
        for slot in patterns[k].slots:
            if slot.attr != "id" and isinstance(slot.value, ast.Var) and slot.value.name == ids[k2]:
                target_id = elements.id_var(j2)
                for j, (etype, slots) in enumerate(elements.items):
                    v = slots.get(slot.attr)
                    if etype == patterns[k].type and isinstance(v, ast.Var) and v.name == target_id and mine_ok(j):
                        return j
    return None
