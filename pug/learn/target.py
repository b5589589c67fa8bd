"""Stage 1 of learning, target analysis (paper §4.2, preliminary steps 2-4).

From a goal on concept T (maybe negated): T's :veracity read through its :binds, its
*graded core* (the expression the veracity clips, pug/algebra.py; ``1 - core`` for a
negated goal), the clipped veracity itself (the executed control step depends on it,
§3.1), T's elements and which attribute of which element each variable of the core
reads. Pure: it reads the knowledge base and returns a `Target`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from pug import algebra, scope
from pug.memory import KnowledgeBase
from pug.scope import free_vars
from pug.state import Goal
from pug.syntax import ast


class LearningFailure(Exception):
    """Why no skill could be learned for a goal (printed and traced, never raised out)."""


@dataclass(frozen=True, slots=True)
class Target:
    concept: ast.Concept
    negated: bool
    head_ids: tuple[str, ...]
    core: ast.Expr  # graded core, in T's variables (1 - core for a negated goal)
    veracity: ast.Expr  # the veracity V the skill's control step (1 - V) reads, clipped to [0, 1]
    elements: tuple[ast.Pattern, ...]
    reads: tuple[tuple[str, int, str], ...]  # (variable, element index, attribute) the core reads
    taken: frozenset[str]  # the variables of T's head and elements: fresh names avoid them
    functions: tuple[ast.Function, ...] = ()  # T's core and veracity as functions, when new
    ahead: int = 0  # steps of lookahead folded into the core (chains, see `lookahead`)

    @property
    def name(self) -> str:
        return self.concept.name

    def read_at(self) -> dict[tuple[int, str], str]:
        return {(i, attr): var for var, i, attr in self.reads}


def analyse_target(kb: KnowledgeBase, goal: Goal) -> Target:
    concept = kb.concepts.get(goal.predicate)
    if concept is None:
        raise LearningFailure(f"{goal.text()}: no concept defines '{goal.predicate}'")
    if concept.veracity is None and not (goal.negated and concept.conditions):
        raise LearningFailure(f"{goal.text()}: concept '{concept.name}' has no :veracity to analyse")
    head_ids = tuple(scope.id_vars(concept.head.get("id")))
    if not head_ids:
        raise LearningFailure(f"{goal.text()}: concept '{concept.name}' has no ^id variables in its head")
    taken = set()  # T's binds are inlined into its functions, so only element variables stay
    for p in (concept.head, *own_elements(kb, concept)):
        taken |= set(scope.pattern_vars(p))
    if concept.veracity is None and goal.negated and concept.conditions:
        return _negated_conjunction(kb, goal, concept, head_ids, taken)
    full = algebra.inline_binds(concept.veracity, concept.binds)
    graded = algebra.graded_core(full, kb.functions)
    if is_affordance(kb, concept):
        gated = _gain_gate(kb, concept)
        if gated is not None:
            graded = algebra.inline_binds(gated, concept.binds)
        graded = open_floors(graded, kb.functions)
    core, veracity, functions = _as_functions(kb, concept.name, graded, algebra.clip01(full))
    elements = own_elements(kb, concept)
    if not goal.negated and concept.conditions:
        # the control step S x M x (1 - V) reads the *belief's* V, the least of the own
        # :veracity and the conditions' (docs/semantics.md, "A target's :conditions")
        items = [(p.type, {s.attr: s.value for s in p.slots}) for p in elements]
        parts, more = _conditions_veracity(kb, concept.conditions, {}, items, taken, ())
        if parts:
            veracity = ast.Call("min", (veracity, *parts))
            functions = (*functions, *(f for f in more if f not in functions))
            elements = tuple(ast.Pattern(t, tuple(ast.Slot(a, v) for a, v in sl.items())) for t, sl in items)
    if goal.negated:
        core = ast.Call("-", (ast.Num(1.0), core))
        veracity = ast.Call("-", (ast.Num(1.0), veracity))
    reads = reads_of(core, own_elements(kb, concept))
    if not reads:
        raise LearningFailure(f"{goal.text()}: the veracity of '{concept.name}' reads no attribute of its elements")
    return _target(concept, goal.negated, head_ids, core, veracity, elements, reads, taken, functions)


def own_elements(kb: KnowledgeBase, concept: ast.Concept) -> tuple[ast.Pattern, ...]:
    """The concept's :elements and the percept patterns among its :conditions (an entity
    type's, not a belief's: docs/language.md lets a condition match a percept, as
    Table 1 (d)'s motive does), which bind the attributes they read the same way."""
    percepts = tuple(c for c in concept.conditions if isinstance(c, ast.Pattern) and c.type not in kb.concepts)
    return (*concept.elements, *percepts)


def _target(concept, negated, head_ids, core, veracity, elements, reads, taken, functions) -> Target:
    return Target(
        concept=concept,
        negated=negated,
        head_ids=head_ids,
        core=core,
        veracity=veracity,
        elements=elements,
        reads=tuple((v, i, a) for v, (i, a) in sorted(reads.items())),
        taken=frozenset(taken),
        functions=tuple(functions),
    )


def _negated_conjunction(kb: KnowledgeBase, goal: Goal, concept: ast.Concept, head_ids, taken: set) -> Target:
    """(not C) for a concept C that is only its :conditions, a conjunction: it holds as
    soon as one condition fails, so its veracity is 1 - the least of theirs (the
    belief's, §2.2). Its graded core follows that veracity where one can move it: 1 -
    the least of the conditions' graded cores (1 - core for a negated condition) while
    that least is below 1, so only progress on the condition that decides the veracity
    counts there. Where every condition still fully holds (each core 1 or more, the
    veracity 0) it is the SUM of each one's distance above 1, so progress on any of them
    is progress (an alarm disarmed by degrees beside a sensor that is simply live,
    whose least would be flat at 1); the sum is 0 or less, so the core rises on
    entering the graded region."""
    items = [(p.type, {s.attr: s.value for s in p.slots}) for p in own_elements(kb, concept)]
    cores, functions = _conditions_veracity(kb, concept.conditions, {}, items, taken, (), graded=True)
    vs, more = _conditions_veracity(kb, concept.conditions, {}, [(t, dict(sl)) for t, sl in items], set(taken), ())
    if not cores:
        raise LearningFailure(f"{goal.text()}: no condition of '{concept.name}' has a veracity to analyse")
    one = ast.Num(1.0)
    least = cores[0] if len(cores) == 1 else ast.Call("min", tuple(cores))
    above = ast.Call("+", tuple(ast.Call("-", (one, ast.Call("max", (one, c)))) for c in cores))
    core = algebra.fold(
        ast.Cond(
            (
                ast.CondClause(ast.Call("<", (least, one)), ast.Call("-", (one, least))),
                ast.CondClause(ast.Sym("t"), above),
            )
        )
    )
    veracity = ast.Call("-", (ast.Num(1.0), vs[0] if len(vs) == 1 else ast.Call("min", tuple(vs))))
    elements = tuple(ast.Pattern(t, tuple(ast.Slot(a, v) for a, v in sl.items())) for t, sl in items)
    reads = reads_of(core, elements)
    if not reads:
        raise LearningFailure(f"{goal.text()}: the conditions of '{concept.name}' read no attribute")
    return _target(concept, True, head_ids, core, veracity, elements, reads, taken, dict.fromkeys((*functions, *more)))


def is_affordance(kb: KnowledgeBase, concept: ast.Concept) -> bool:
    """Whether `concept` is a skill's affordance (``affords-SKILL``, named in that skill's
    :conditions), learned now or loaded from a learned file."""
    skill = kb.skills.get(concept.name.removeprefix("affords-"))
    return (
        concept.name.startswith("affords-")
        and skill is not None
        and any(isinstance(c, ast.Pattern) and c.type == concept.name for c in skill.conditions)
    )


def reads_rest_point(kb: KnowledgeBase, concept: ast.Concept) -> bool:
    """Whether a concept judges a chain at its rest point: a chain skill's affordance,
    whose binds or veracity call a learned ``*T-rest`` (pug/learn/chain.py)."""
    exprs = [b.expr for b in concept.binds] + ([concept.veracity] if concept.veracity is not None else [])
    return any(op.endswith("-rest") and op in kb.functions for e in exprs for op in algebra.calls(e))


def _gain_gate(kb: KnowledgeBase, concept: ast.Concept) -> ast.Expr | None:
    """The graded core of a learned affordance, ``(cond ((<= ?gain F) (/ (- ?gain F) S))
    (t (/ ?best S)))``, where its ?gain and ?best can disagree: where drift can balance
    the executed step (its zero clause ``((<= ?gain F) 0.0)`` has a floor F above 0,
    pug/learn/build.py) or where it judges a chain at its rest point (braking makes the
    rest point non-monotone in the rate). The plain core ?best / S reads the better of
    the executed and the full step, so it stays above 0 where the executed step's gain
    sinks to the floor and the affordance is 0 (a rotor coasting its sample into the
    goal): a support raising it would promise a rise of an affordance that falls to 0.
    Below the floor the core is the gain's distance from it, so a support still sees a
    step toward the floor as progress. None elsewhere: for a one-step reading with no
    drift, monotone or single-peaked in the control, the executed step (1 - V of the
    full one) gains nothing only where the full step gains nothing either."""
    veracity = concept.veracity
    if not isinstance(veracity, ast.Cond):
        return None
    cs = veracity.clauses
    last = cs[-1].value
    if not (isinstance(last, ast.Call) and last.op == "/" and len(last.args) == 2):
        return None
    for c in cs[:-1]:
        test = c.test
        if not (
            isinstance(test, ast.Call)
            and test.op == "<="
            and isinstance(test.args[0], ast.Var)
            and isinstance(floor := test.args[1], ast.Num)
            and c.value == ast.Num(0.0)
        ):
            continue
        if floor.value > 0.0 or reads_rest_point(kb, concept):
            below = ast.Call("/", (ast.Call("-", (test.args[0], floor)), last.args[1]))
            return ast.Cond((ast.CondClause(test, below), ast.CondClause(ast.Sym("t"), last)))
        return None
    return None


def open_floors(e: ast.Expr, functions: Mapping[str, ast.Function] | None = None) -> ast.Expr:
    """An affordance's core with every floor of its gates taken off: ``(max 0 (- ?p 2))``,
    a press that moves only above 2 bar, becomes ``(- ?p 2)``. Its core is then graded
    where the gate is shut, so a step toward the gate's opening counts as progress
    (§4.4's recursion would otherwise find the pump's affordance 0 over the whole
    interval below 2, and stall). Ceilings (``min``) stay: past saturation nothing more
    is gained. A user function that is itself a floor, ``(function *above (?x ?y) (max 0
    (- ?x ?y)))``, is read through (`functions`); other calls are left alone, so the
    1 - V of the executed step keeps its clips, and so does a guard inside a function
    (the rover's ``(sqrt (max 0 ...))``)."""
    functions = functions or {}
    match e:
        case ast.Call(op="max", args=args) if _floor(e):
            return open_floors(next(a for a in args if not algebra.is_constant(a)), functions)
        case ast.Call(op="if", args=(test, then, other)) if _margin(test) is not None and (
            shut := _shut_side(then, other)
        ):
            # a gate that opens at a step, (if (> ?g 0.2) (* 3 ?u) 0): its shut side, the
            # constant, is graded by how far the test is from flipping, as a floor's is
            margin = _margin(test)
            if shut == "else":
                return ast.Call("if", (test, open_floors(then, functions), ast.Call("+", (other, margin))))
            return ast.Call("if", (test, ast.Call("-", (then, margin)), open_floors(other, functions)))
        case ast.Call(op=op, args=args) if op in functions and _gate(functions[op].body):
            fn = functions[op]
            args = tuple(open_floors(a, functions) for a in args)
            body = open_floors(fn.body, {k: f for k, f in functions.items() if k != op})  # no recursion
            return algebra.substitute(body, dict(zip(fn.params, args, strict=True)))
        case ast.Call(op=op, args=args):
            return ast.Call(op, tuple(open_floors(a, functions) for a in args))
        case ast.Cond(clauses=cs):
            return ast.Cond(
                tuple(ast.CondClause(open_floors(c.test, functions), open_floors(c.value, functions)) for c in cs)
            )
    return e


def _shut_side(then: ast.Expr, other: ast.Expr) -> str | None:
    """Which branch of an if is a gate's shut side: the constant one, or of two
    constants the lesser ((if T 3 0) once the control is put in at full); None when
    neither or the two are equal (no gate)."""
    if algebra.is_constant(then) != algebra.is_constant(other):
        return "else" if algebra.is_constant(other) else "then"
    if algebra.is_constant(then):
        a, b = algebra.constant_value(then), algebra.constant_value(other)
        if isinstance(a, (int, float)) and isinstance(b, (int, float)) and a != b:
            return "else" if b < a else "then"
    return None


def _margin(test: ast.Expr) -> ast.Expr | None:
    """How far a comparison holds, (- a b) for (> a b) and (>= a b), (- b a) for (< a b)
    and (<= a b): above 0 where it is true; None for any other test."""
    if not (isinstance(test, ast.Call) and test.op in (">", ">=", "<", "<=") and len(test.args) == 2):
        return None
    a, b = test.args
    return ast.Call("-", (a, b) if test.op in (">", ">=") else (b, a))


def _floor(e: ast.Expr) -> bool:
    """Whether e is a floor, (max C x) with C constant."""
    return (
        isinstance(e, ast.Call)
        and e.op == "max"
        and len(e.args) == 2
        and sum(algebra.is_constant(a) for a in e.args) == 1
    )


def _gate(body: ast.Expr) -> bool:
    """Whether a function's body is a gate: a floor that is not a veracity clipped to
    [0, 1], (max 0 (min 1 x))."""
    if not _floor(body):
        return False
    inner = next(a for a in body.args if not algebra.is_constant(a))
    return not (isinstance(inner, ast.Call) and inner.op == "min" and any(algebra.is_constant(a) for a in inner.args))


def reads_of(core: ast.Expr, elements) -> dict[str, tuple[int, str]]:
    """variable -> (element index, attribute) for each variable the core reads, at its
    first slot among `elements`."""
    reads: dict[str, tuple[int, str]] = {}
    for var in sorted(free_vars(core)):
        for i, p in enumerate(elements):
            for slot in p.slots:
                if slot.attr != "id" and isinstance(slot.value, ast.Var) and slot.value.name == var:
                    reads.setdefault(var, (i, slot.attr))
    return reads


def _as_functions(kb: KnowledgeBase, name: str, core: ast.Expr, veracity: ast.Expr):
    """T's graded core and clipped veracity as calls of two functions, ``*T`` and
    ``*T-v``, over the variables they read: a learned affordance then names its
    target instead of inlining it, and recursion stays linear in size. Functions
    already in the knowledge base with the same body are reused."""
    params = tuple(sorted(free_vars(core) | free_vars(veracity)))
    calls, new = [], []
    for fname, body in ((f"*{name}", core), (f"*{name}-v", veracity)):
        fn = ast.Function(fname, params, body)
        n = 2
        while fname in kb.functions and kb.functions[fname] != fn:
            fname = f"*{name}-{n}" if not fn.name.endswith("-v") else f"*{name}-{n}-v"
            fn = ast.Function(fname, params, body)
            n += 1
        if fname not in kb.functions:
            new.append(fn)
        calls.append(ast.Call(fname, tuple(ast.Var(p) for p in params)))
    return calls[0], calls[1], tuple(new)


def conditions_weight(kb: KnowledgeBase, conditions, items: list, taken: set) -> ast.Expr | None:
    """The veracity of a process's :conditions, their conjunction, as one expression
    over the elements `items` (which gain the slots it reads): what the world weighs
    the process's increments by (`state.CProcess.increments`). Each condition's clipped
    veracity is written out, not named by a function, since no learned form defines
    it. None when no condition has a veracity to read (percepts, crisp beliefs, or a
    condition on entities beyond `items`: it holds, or not, as a gate)."""
    parts, _functions = _conditions_veracity(kb, conditions, {}, items, taken, (), inline=True)
    if not parts:
        return None
    return parts[0] if len(parts) == 1 else ast.Call("min", tuple(parts))


def _conditions_veracity(
    kb: KnowledgeBase,
    conditions,
    names: dict,
    items: list,
    taken: set,
    seen: tuple,
    *,
    graded: bool = False,
    inline: bool = False,
):
    """The veracities of a concept's :conditions as expressions over the target's
    elements `items` (type, attribute -> value), which gain the slots they read
    (``^temperature ?c`` on the tub); `names` maps the concept's variables to the
    target's. A condition whose entities are not the target's own elements (it would
    need a join of its own) or that is a percept pattern is left out: it holds, or
    not, whenever the belief does. `graded`: each condition's graded core instead of
    its clipped veracity (a negated condition's is 1 - core). `inline`: the clipped
    veracity written out, with no new function. Returns (expressions, new functions)."""
    parts: list[ast.Expr] = []
    functions: list[ast.Function] = []
    for cond in conditions:
        negated = isinstance(cond, ast.Not)
        pattern = cond.pattern if negated else cond
        cc = kb.concepts.get(pattern.type)
        if cc is None or cc.name in seen:
            continue
        trial = [(t, dict(sl)) for t, sl in items]
        mine = _unify_condition(cc, algebra.rename_pattern(pattern, _var_names(names)), trial, taken)
        if mine is None:
            continue
        own: list[ast.Expr] = []
        if cc.veracity is not None and inline:
            own.append(algebra.substitute(algebra.clip01(algebra.inline_binds(cc.veracity, cc.binds)), mine))
        elif cc.veracity is not None:
            full = algebra.inline_binds(cc.veracity, cc.binds)
            core, v, new = _as_functions(kb, cc.name, algebra.graded_core(full, kb.functions), algebra.clip01(full))
            own.append(algebra.substitute(core if graded else v, mine))
            functions += [f for f in new if graded or f.name.endswith("-v")]
        deeper, new = _conditions_veracity(
            kb, cc.conditions, mine, trial, taken, (*seen, cc.name), graded=graded, inline=inline
        )
        own += deeper
        functions += new
        if not own:
            continue
        v = own[0] if len(own) == 1 else ast.Call("min", tuple(own))
        parts.append(ast.Call("-", (ast.Num(1.0), v)) if negated else v)
        items[:] = trial
    return parts, tuple(functions)


def _var_names(names: dict) -> dict[str, str]:
    return {k: v.name for k, v in names.items() if isinstance(v, ast.Var)}


def _unify_condition(cc: ast.Concept, pattern: ast.Pattern, items: list, taken: set) -> dict | None:
    """cc's variables -> the target's, its elements found among the target's by ^id
    (slots it reads are added to them), or None when that cannot be done."""
    head, mine = cc.head.get("id"), pattern.get("id")
    heads = head.items if isinstance(head, ast.Tuple) else (head,)
    given = mine.items if isinstance(mine, ast.Tuple) else (mine,)
    if len(heads) != len(given) or not all(
        isinstance(h, ast.Var) and isinstance(g, ast.Var) for h, g in zip(heads, given, strict=True)
    ):
        return None
    names: dict[str, ast.Expr] = {h.name: g for h, g in zip(heads, given, strict=True)}
    for e in cc.elements:
        ident = e.get("id")
        if not isinstance(ident, ast.Var) or ident.name not in names:
            return None
        slots = next((sl for t, sl in items if t == e.type and sl.get("id") == names[ident.name]), None)
        if slots is None:
            return None
        for slot in e.slots:
            if slot.attr == "id":
                continue
            have = slots.get(slot.attr)
            if isinstance(slot.value, ast.Var):
                if slot.value.name in names:
                    if have != names[slot.value.name]:
                        return None
                elif isinstance(have, ast.Var):
                    names[slot.value.name] = have
                elif have is None:
                    names[slot.value.name] = slots[slot.attr] = ast.Var(fresh(slot.value.name, taken))
                else:
                    return None
            elif have != slot.value:
                return None
    return names


def fresh(base: str, taken: set[str]) -> str:
    """A variable name not in `taken` (which it joins): base, base2, base3, ..."""
    name, n = base, 2
    while name in taken:
        name, n = f"{base}{n}", n + 1
    taken.add(name)
    return name


def lookahead(target: Target, elements: tuple[ast.Pattern, ...], drift: dict[str, list[ast.Expr]], taken) -> Target:
    """The target one step ahead (paper §7, "deeper lookahead"): its core with every
    attribute it reads advanced by the increments of the processes that no control
    drives (`drift`: variable -> increments). A control that changes only a *rate*
    (a valve's opening, a cart's velocity) then shows in the core: the level the rate
    moves is read through it. The new core reads the merged `elements`."""
    mapping = {v: algebra.fold(ast.Call("+", (ast.Var(v), *ds))) for v, ds in drift.items()}
    core = algebra.fold(algebra.substitute(target.core, mapping))
    reads = reads_of(core, elements)
    return Target(
        concept=target.concept,
        negated=target.negated,
        head_ids=target.head_ids,
        core=core,
        veracity=target.veracity,
        elements=elements,
        reads=tuple((v, i, a) for v, (i, a) in sorted(reads.items())),
        taken=frozenset(taken),
        functions=target.functions,
        ahead=target.ahead + 1,
    )
