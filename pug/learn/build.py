"""Stages 4 and 5 of learning: the skill (paper §4.2, steps 7-10) and its affordance
concept (§4.3), built from a target, its retrieved processes and a control choice.

The affordance concept judges the step the skill actually executes (§3.1: S x M x
(1 - V)): ``?next`` is the target's core after that step and ``?gain`` = ?next - ?now.
Its veracity is 0 when that gain is 0 or less (§4.3: "zero when this sum is zero or
less"); otherwise it grades the better of the executed and the full-effect step
(``?full``, control at S x M) against ?umax, the full step's largest gain over the
reachable range (§4.3: "one when this sum is maximized"), so a step that would
overshoot a peak at full effect still affords the smaller step actually taken.
Fresh names (?now, ?next, ?full, ?gain, ?best, suffixed when the target already uses
them) never capture a user's variables. Pure: returns the forms, the caller adds them.
"""

from __future__ import annotations

from pug import algebra
from pug.learn.analyse import Choice, resolution
from pug.learn.retrieve import Control, Retrieval
from pug.learn.target import Target, fresh
from pug.scope import condition_pattern, free_vars, pattern_vars
from pug.syntax import ast

AFFORDS = "affords-"


def skill_name(choice: Choice, target: Target, taken: set[str]) -> str:
    """STEM-plus|minus-to-TARGET, or STEM-plus|minus-for-SKILL when the target is a
    learned skill's affordance concept: ``turn-plus-for-move-plus``."""
    control = choice.gains.control
    stem = control.attr[:-5] if control.attr.endswith("-rate") else control.attr
    action = f"{stem}-{'plus' if choice.gains.sign > 0 else 'minus'}"
    name = target.name
    if name.startswith(AFFORDS) and not target.negated:
        served = name[len(AFFORDS) :]
        short = served.split("-to-")[0].split("-for-")[0]
        base = f"{action}-for-{short}"
    else:
        base = f"{action}-to-{'not-' if target.negated else ''}{name}"
    return unique(base, taken)


def unique(name: str, taken: set[str]) -> str:
    if name not in taken:
        return name
    n = 2
    while f"{name}-{n}" in taken:
        n += 1
    return f"{name}-{n}"


def build(
    target: Target, retrieval: Retrieval, choice: Choice, skill: str, concept: str
) -> tuple[ast.Skill, ast.Concept]:
    g = choice.gains
    taken = set(retrieval.taken)
    v_now, v_next, v_full, v_gain, v_best = (fresh(n, taken) for n in ("now", "next", "full", "gain", "best"))
    now, gain, best = ast.Var(v_now), ast.Var(v_gain), ast.Var(v_best)
    binds = (
        ast.Bind(v_now, algebra.fold(g.now)),
        ast.Bind(v_next, algebra.fold(g.exec_next)),
        ast.Bind(v_full, algebra.fold(g.full_next)),
        ast.Bind(v_gain, ast.Call("-", (ast.Var(v_next), now))),
        ast.Bind(v_best, ast.Call("max", (gain, ast.Call("-", (ast.Var(v_full), now))))),
    )
    umax = ast.Num(choice.umax)
    # no gain counts below what ?umax can grade where drift can balance the step
    floor = ast.Num(resolution(choice.umax) if g.balanced else 0.0)
    keep = kept_elements(target, retrieval, g.control)
    veracity = ast.Cond(
        (
            *_one_entity_two_roles(keep, g.control),
            ast.CondClause(ast.Call("<=", (gain, floor)), ast.Num(0.0)),
            ast.CondClause(ast.Call(">=", (best, umax)), ast.Num(1.0)),
            ast.CondClause(ast.Sym("t"), ast.Call("/", (best, umax))),
        )
    )
    used = set()
    for b in binds:
        used |= free_vars(b.expr)
    target_id = target.concept.head.get("id")
    # the controlled entity joins the ids when the target does not name it: each of two
    # taps feeding one shower is then an intention of its own, judged by its own affordance
    ids = target.head_ids if g.control.entity_var in target.head_ids else (*target.head_ids, g.control.entity_var)
    id_value = target_id if ids == target.head_ids else ast.Tuple(tuple(ast.Var(v) for v in ids))
    # a process's :conditions weigh only its own term; when that term is all the
    # control does, they gate the affordance as a whole, and recursion can pursue them
    # like any gate (docs/learning.md)
    driving = [i for i in retrieval.instances if i.drives(g.control)]
    conditions = driving[0].conditions if len(driving) == 1 else ()
    # the links the conditions go through stay (the heater's ^mains names the supply
    # that must be on, not any supply)
    for c in conditions:
        used |= set(pattern_vars(condition_pattern(c)))
    joins = _shared(keep)
    affordance = ast.Concept(
        head=ast.Pattern(concept, (ast.Slot("id", id_value),)),
        elements=tuple(_pruned(p, used | joins, keep) for p in keep),
        conditions=conditions,
        binds=binds,
        veracity=veracity,
    )
    target_pattern = ast.Pattern(target.name, (ast.Slot("id", target_id),))
    head_args = tuple(ast.Var(v) for v in ids)
    ids = {element_id(p) for p in keep}
    new = ast.Skill(
        head=ast.Head(skill, head_args),
        elements=tuple(_skeleton(p, ids | joins) for p in keep),
        # a drift alternative the learning state lacked is absent where the skill applies:
        # its affordance sums no term for it (a skill matches existentially otherwise)
        conditions=(
            ast.Pattern(concept, (ast.Slot("id", id_value),)),
            *(ast.Not(p) for p in retrieval.absent if _links_within(p, ids)),
        ),
        control=(
            ast.Pattern(
                g.control.entity_type,
                (
                    ast.Slot("id", ast.Var(g.control.entity_var)),
                    ast.Slot(g.control.attr, ast.Sym("+" if g.sign > 0 else "-")),
                ),
            ),
        ),
        target=ast.Not(target_pattern) if target.negated else target_pattern,
    )
    return new, affordance


def element_id(p: ast.Pattern) -> str | None:
    """The variable of a pattern's ^id, or None."""
    v = p.get("id")
    return v.name if isinstance(v, ast.Var) else None


def kept_elements(target: Target, retrieval: Retrieval, control: Control) -> list[ast.Pattern]:
    """The affordance's elements, in the merged order: those carrying the head's ids or
    the control's entity, every element a process term of the affordance stands on
    (§4.2 puts the attributes {B} of the processes in the skill's :elements), and any
    other that reads an attribute the affordance uses. A term's elements include
    those that only *link* others: the wall whose ^between and ^and name the two rooms
    it couples, so the learned skill applies only where such a wall is. The terms are
    those of drift and of the processes this control drives; others rest."""
    on = {i for inst in retrieval.instances if not inst.controls or inst.drives(control) for i in inst.uses}
    used = free_vars(target.core) | free_vars(target.veracity)
    for inst in retrieval.instances:
        if not inst.controls or inst.drives(control):
            for _v, delta in inst.increments:
                used |= free_vars(delta)
    used -= {v for inst in retrieval.instances for v, _c in inst.controls}
    kept = [
        p
        for i, p in enumerate(retrieval.elements)
        if i in on
        or element_id(p) in target.head_ids
        or element_id(p) == control.entity_var
        or any(isinstance(s.value, ast.Var) and s.value.name in used for s in p.slots if s.attr != "id")
    ]
    own = len(target.elements)  # the target's own come first, in the user's order
    return kept[:own] + _by_distance(kept[:own], kept[own:])


def _by_distance(own: list[ast.Pattern], extra: list[ast.Pattern]) -> list[ast.Pattern]:
    """The extra elements by how many links away from the target's own they are, then
    type and attributes: an order that does not depend on the order of any process's
    :elements (the heater and the wall next to the room, then the room beyond the wall)."""

    def refs(p: ast.Pattern) -> set[str]:
        return {s.value.name for s in p.slots if s.attr != "id" and isinstance(s.value, ast.Var)}

    rank: dict[int, int] = {}
    ids = {element_id(p) for p in own}  # ids reached so far ...
    named = set().union(*map(refs, own))  # ... and the ids their slots name
    level = 1
    while len(rank) < len(extra):
        now = [k for k, p in enumerate(extra) if k not in rank and (element_id(p) in named or refs(p) & ids)]
        if not now:
            break
        for k in now:
            rank[k] = level
            ids.add(element_id(extra[k]))
            named |= refs(extra[k])
        level += 1

    def key(k: int):
        p = extra[k]
        return (rank.get(k, level), p.type, tuple(sorted(s.attr for s in p.slots)))

    return [extra[k] for k in sorted(range(len(extra)), key=key)]


def _one_entity_two_roles(keep: list[ast.Pattern], control: Control) -> tuple[ast.CondClause, ...]:
    """A first clause giving 0 where the controlled entity also fills another element
    of its type (a slider that is both the middle and an end, S1 S1 S2): the gains
    were derived with the control moving only its own role, and an entity bound twice
    moves in both."""
    others = [
        ast.Call("=", (ast.Var(control.entity_var), ast.Var(v)))
        for p in keep
        if p.type == control.entity_type and (v := element_id(p)) is not None and v != control.entity_var
    ]
    if not others:
        return ()
    return (ast.CondClause(others[0] if len(others) == 1 else ast.Call("or", tuple(others)), ast.Num(0.0)),)


def _links_within(p: ast.Pattern, ids: set[str | None]) -> bool:
    """Whether every variable of a negated pattern is an id of the skill's elements
    (a free one would match anything and rule the skill out where it applies)."""
    return all(s.value.name in ids for s in p.slots if isinstance(s.value, ast.Var))


def _shared(keep: list[ast.Pattern]) -> set[str]:
    """Variables in the slots of two or more elements: a join on a value they share
    rather than an id (a pump and the tanks on its ^circuit), kept like a link."""
    seen: set[str] = set()
    shared: set[str] = set()
    for p in keep:
        for name in {s.value.name for s in p.slots if s.attr != "id" and isinstance(s.value, ast.Var)}:
            (shared if name in seen else seen).add(name)
    return shared


def _pruned(p: ast.Pattern, used: set[str], keep: list[ast.Pattern]) -> ast.Pattern:
    """Drop attribute slots the affordance does not read; ids, constants and links stay."""
    ids = {element_id(k) for k in keep}
    slots = tuple(
        s
        for s in p.slots
        if s.attr == "id" or not isinstance(s.value, ast.Var) or s.value.name in used or s.value.name in ids
    )
    return ast.Pattern(p.type, slots)


def _skeleton(p: ast.Pattern, ids: set[str | None]) -> ast.Pattern:
    """A skill element: ids, constants and links between elements (§4.2 puts {B} in the
    skill's :elements; pug keeps the numbers in the affordance, see docs/learning.md)."""
    slots = tuple(
        s
        for s in p.slots
        if s.attr == "id" or not isinstance(s.value, ast.Var) or (s.value.name in ids and s.value.name is not None)
    )
    return ast.Pattern(p.type, slots)
