"""Stage 3 of learning, control analysis (paper §4.2 steps 8-9, §4.3, §4.4).

For each control C of the retrieved processes and each sign S, three expressions in
the merged elements' variables, built by substituting the processes' summed increments
into the target's core (§4.3, §4.5):

* the *full* gain: core after one step with C = S x M, other controls at rest, minus
  core now (processes driven by no control, such as drift, still run);
* the *marginal* gain: the full gain minus the gain of the step with C at rest too,
  i.e. what the control itself contributes;
* the *executed* gain: as the full gain with C = S x M x (1 - V), the step a skill
  actually takes while its target has veracity V (§3.1); and its *executed share*,
  the executed gain minus the rest step's, what the control adds to that step.

Whether and which way a control can help is decided on these expressions over the
*reachable range* of their variables (`ranges`), not over a few probe states: the
largest marginal gain of each sign is found by maximising the expression over that
box (`maximise`: branch and bound on the interval enclosures of `interval.py`, so that
"no gain anywhere" is proven where the bounds settle, and a narrow window of gain is
found where a grid of probes has no point). A control whose gain is 0 in the current state (a gate that is
closed) is still learned when its gain is positive somewhere in the range. The same
maximum of the full gain is ?umax, the affordance's bound (docs/learning.md).
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

from pug import algebra
from pug.errors import PugError
from pug.expr import FAULTS, Compiled, FunctionLibrary, compile_expr
from pug.learn import cache, interval
from pug.learn.retrieve import Control, Retrieval
from pug.learn.target import Target
from pug.memory import KnowledgeBase
from pug.scope import free_vars
from pug.syntax import ast

EPS = 1e-9
SAME_BEST = 0.01  # best gains this close (relatively) count as equal: the current state decides
GRID = 32  # cells per coordinate in one line search of the local ascent
WORK = 1500  # the branch and bound's budget: boxes split x nodes per evaluation ...
BOXES = (6, 48)  # ... as boxes, kept within these
ROUNDING = 1e-12  # relative error allowed a float evaluation at a box's centre
GAP = 0.05  # an upper bound within this fraction of the best value found settles a maximisation


@dataclass(frozen=True, slots=True)
class Gains:
    """The gain expressions of one control and sign."""

    control: Control
    sign: float
    now: ast.Expr  # the target's core now
    full_next: ast.Expr  # the core after a full-effect step
    exec_next: ast.Expr  # the core after the executed step S x M x (1 - V)
    marginal: ast.Expr
    exec_rest: ast.Expr  # the core after a step with C at rest too (drift alone)
    # drift (a process no control drives) changes what the control changes: the
    # executed step can balance it, and its gain fall to rounding at the balance
    balanced: bool = False


@dataclass(frozen=True, slots=True)
class Choice:
    """A control and sign worth a skill, with its affordance's bound."""

    gains: Gains
    umax: float  # largest full gain over the reachable range
    helps_now: bool


def gains(target: Target, retrieval: Retrieval, control: Control, sign: float) -> Gains | None:
    """The gain expressions, or None when the control drives nothing the core reads."""

    def next_core(value: ast.Expr | None) -> tuple[ast.Expr, bool]:
        mapping: dict[str, list[ast.Expr]] = {}
        driven = False
        for inst in retrieval.instances:
            if not inst.controls:
                drifting.update(var for var, _d in inst.increments)
            if inst.controls and not inst.drives(control):
                continue  # driven only by other controls, which rest
            ctl = {v: (value if c == control and value is not None else ast.Num(0.0)) for v, c in inst.controls}
            driven |= inst.drives(control)
            for var, delta in inst.increments:
                if inst.weight is not None and inst.drives(control):
                    # the world weighs the term by the process's conditions (a lid half open)
                    delta = ast.Call("*", (delta, inst.weight))
                mapping.setdefault(var, []).append(algebra.fold(algebra.substitute(delta, ctl)))
        nxt = {v: algebra.fold(ast.Call("+", (ast.Var(v), *ds))) for v, ds in mapping.items()}
        return algebra.substitute(target.core, nxt), driven

    drifting: set[str] = set()
    full, driven = next_core(ast.Num(sign * control.max))
    if not driven:
        return None
    moved = {var for inst in retrieval.instances if inst.drives(control) for var, _d in inst.increments}
    rest, _ = next_core(None)
    step = ast.Call("*", (ast.Num(sign * control.max), ast.Call("-", (ast.Num(1.0), target.veracity))))
    executed, _ = next_core(step)
    return Gains(
        control=control,
        sign=sign,
        now=target.core,
        full_next=algebra.fold(full),
        exec_next=algebra.fold(executed),
        marginal=algebra.fold(ast.Call("-", (full, rest))),
        exec_rest=algebra.fold(rest),
        balanced=bool(moved & drifting),
    )


@dataclass(frozen=True, slots=True)
class Analysis:
    """What the analysis of every control shares on one learner call: the target, its
    retrieval in the current state (`env`), the function library and the reachable
    range, each computed once."""

    kb: KnowledgeBase
    target: Target
    retrieval: Retrieval
    env: dict
    library: FunctionLibrary
    box: dict[str, tuple[float, float]]


def prepare(kb: KnowledgeBase, target: Target, retrieval: Retrieval, env: dict) -> Analysis:
    library = FunctionLibrary({**kb.functions, **{f.name: f for f in target.functions}})
    return Analysis(kb, target, retrieval, env, library, ranges(kb, target, retrieval, env, library))


def choose(
    analysis: Analysis,
    control: Control,
    known: set[float],
    barred: dict[float, str] | None = None,
    *,
    eager: bool = False,
) -> Choice | str:
    """The sign to learn for `control` (skipping signs in `known` and in `barred`, sign
    -> why it may not be learned), or why none.

    The sign whose marginal gain is larger somewhere in the reachable range; when both
    are about equal (a move or a turn, by symmetry; heating vs cooling) the one after
    which no harm can follow when only one is and the target is not negated
    (`harm_free`: a robot moving forward cannot be backing into anything), else the
    one that helps more in the current state, then +. A sign already learned never blocks the other: that one is learned
    as soon as the state calls for it (it helps now). A barred sign (a
    supporting step that would lower the goal it serves, see `Learner`) is never
    learned; the other sign still may be. `eager` (a chain, judged at its rest point):
    the other sign is learned once it helps anywhere in the range, not only now, since
    a rate that was got going must be braked, and the moment braking starts to help
    may come while the learner is not asked (it retries a goal only after a while)."""
    barred = barred or {}
    library, box, env = analysis.library, analysis.box, analysis.env
    by_sign: dict[float, tuple[Gains, float, float, float, float]] = {}
    for sign in (1.0, -1.0):
        g = gains(analysis.target, analysis.retrieval, control, sign)
        if g is None:
            return "it drives no process that changes what the target reads"
        marginal = compile_expr(g.marginal, library)
        executed = _diff(g.exec_next, g.now, library)
        now_m = _safe(marginal, env)
        now_e = _safe(executed, env)
        now_e = now_e if now_e is not None else 0.0
        share = _safe(_diff(g.exec_next, g.exec_rest, library), env)
        # the current state is in the range, and there the step actually taken counts
        # too (near a set-point a full step overshoots where the executed one helps),
        # but only as far as the control makes it help: a gain that is all drift (a
        # pump run backward that does nothing while the rain fills the tank) is no
        # reason for a skill (§3.2: executing it raises the target because of it)
        helps = now_e if share is not None and share > EPS else 0.0
        best = max(maximise(marginal, box, env), helps)
        by_sign[sign] = (g, best, now_m if now_m is not None else 0.0, helps, now_e)
    (_, best_p, now_p, *_), (_, best_m, now_m, *_) = by_sign[1.0], by_sign[-1.0]
    if max(best_p, best_m) <= EPS:
        return "neither sign raises it anywhere in the reachable range"
    shut = max(abs(now_p), abs(now_m), abs(by_sign[1.0][4]), abs(by_sign[-1.0][4])) <= EPS
    opened = _opened_now(analysis, by_sign) if shut else None
    if opened is not None:
        # no effect at all here, a shut gate: the state calls for the sign that helps
        # here once it opens (a turn that only loses either way is no gate)
        order = [1.0, -1.0] if opened[1.0] > opened[-1.0] else [-1.0, 1.0]
    elif abs(best_p - best_m) > SAME_BEST * max(abs(best_p), abs(best_m)):
        order = [1.0, -1.0] if best_p > best_m else [-1.0, 1.0]
    else:
        # the target cannot tell them apart, the knowledge's harms can: a robot backing
        # into what it cannot see ahead. Not for a maintenance subgoal (a negated
        # target): its skill acts beside the danger, where the state must decide
        # (docs/semantics.md §4)
        safe = harm_free(analysis.kb, control, library) if not analysis.target.negated else {1.0: True, -1.0: True}
        if safe[1.0] != safe[-1.0]:
            order = [1.0, -1.0] if safe[1.0] else [-1.0, 1.0]
        else:
            order = [1.0, -1.0] if now_p >= now_m else [-1.0, 1.0]
    first, second = order
    if first not in known and first not in barred:
        sign = first
    elif (
        second not in known
        and second not in barred
        and by_sign[second][1] > EPS
        and (eager or by_sign[second][3] > EPS)
    ):
        sign = second
    elif first in barred:
        return barred[first]
    else:
        return "already learned"
    g = by_sign[sign][0]
    full = _diff(g.full_next, g.now, library)
    umax = maximise(full, box, env)
    if umax <= EPS:
        return "its full step never raises the target in the reachable range"
    return Choice(g, _round6(umax), by_sign[sign][3] > EPS)


def harm_free(kb: KnowledgeBase, control: Control, library: FunctionLibrary) -> dict[float, bool]:
    """sign -> whether no harm can follow from driving the control that way: every
    concept a motive may value below 0 that reads the control's attribute (its entity's
    last value, as `robot-backing-into` reads ^move-rate) has veracity 0 wherever that
    attribute has this sign, whatever else holds (proven on the veracity's interval
    enclosure, every other variable unbounded). A harm that does not read the control
    weighs both signs alike and is left out."""
    out = {1.0: True, -1.0: True}
    for motive in kb.motives:
        concept = kb.concepts.get(motive.head.type)
        if concept is None or concept.veracity is None or not _may_be_negative(motive.function):
            continue
        reads = [
            s.value.name
            for p in concept.elements
            if p.type == control.entity_type
            for s in p.slots
            if s.attr == control.attr and isinstance(s.value, ast.Var)
        ]
        if not reads:
            continue
        veracity = algebra.inline_binds(concept.veracity, concept.binds)
        tree = interval.enclosure(veracity, library)
        for sign in (1.0, -1.0):
            ends = sorted((sign * EPS * control.max, sign * control.max))
            env = {v: (interval.WHOLE, None) for v in free_vars(veracity)}
            env.update({v: ((ends[0], ends[1]), None) for v in reads})
            value, _grad = tree(env)
            hi = interval.number(value)[1] if value is not None and interval.number(value) is not None else 0.0
            if hi > EPS:
                out[sign] = False
    return out


def _may_be_negative(e: ast.Expr | None) -> bool:
    """Whether a motive's function may value a belief below 0 (any non-constant may)."""
    match e:
        case None:
            return False
        case ast.Num(value=v):
            return v < 0
        case ast.Cond(clauses=cs):
            return any(_may_be_negative(c.value) for c in cs)
    return True


def _opened_now(analysis: Analysis, by_sign: dict) -> dict[float, float] | None:
    """Each sign's marginal gain in the current state with its gates opened: the
    attributes the gain reads but the target does not (a gear's engagement, a valve's
    opening) set to whichever end of their range makes the gain largest. None when
    no gate opened lets one sign help here and not the other (then the range decides)."""
    library, box, env = analysis.library, analysis.box, analysis.env
    core_reads = free_vars(analysis.target.core)
    fns = {sign: compile_expr(g.marginal, library) for sign, (g, *_rest) in by_sign.items()}
    gates = sorted(
        v
        for g, *_rest in by_sign.values()
        for v in free_vars(g.marginal)
        if v not in core_reads and v in box and box[v][0] < box[v][1]
    )
    gates = sorted(set(gates))
    if not gates or len(gates) > 4:
        return None
    best: dict[float, float] | None = None
    for ends in itertools.product(*(box[v] for v in gates)):
        at = {**env, **dict(zip(gates, ends, strict=True))}
        now = {sign: (_safe(fn, at) or 0.0) for sign, fn in fns.items()}
        if best is None or max(now.values()) > max(best.values()):
            best = now
    if best is None or max(best.values()) <= EPS or abs(best[1.0] - best[-1.0]) <= EPS:
        return None
    return best


def gain_now(analysis: Analysis, control: Control, sign: float) -> float | None:
    """What one full step of `control` with `sign`, every other control at rest, adds
    to the target's core in the current state (None when it drives nothing the target
    reads): how a supporting step would move a goal above the one it serves."""
    g = gains(analysis.target, analysis.retrieval, control, sign)
    return None if g is None else _safe(compile_expr(g.marginal, analysis.library), analysis.env)


def _diff(a: ast.Expr, b: ast.Expr, library: FunctionLibrary):
    return compile_expr(ast.Call("-", (a, b)), library)


# ---------------------------------------------------------------- the reachable range

HORIZON = 36  # cycles of full effect that bound how far a control pushes what it drives freely


def ranges(
    kb: KnowledgeBase, target: Target, retrieval: Retrieval, env: dict, library: FunctionLibrary
) -> dict[str, tuple[float, float]]:
    """variable -> [lo, hi] it can reach (docs/learning.md, "The reachable range"):

    * an attribute no process changes stays where it is;
    * one some process changes spans its current value, 0, every constant the
      target's veracity compares it with and every unchanging attribute it compares
      it with or subtracts from it (a set-point ``(- ?c ?want)``), and where its own
      increment vanishes with the control at either extreme (a valve cranked open
      stops at 1: ``(* 0.2 ?k (- 1 ?o))``), when that increment reads nothing else;
    * one a control drives at a rate that does not depend on it (a turn changing an
      angle, a force moving a cart) can be pushed further: the span is widened either
      way by what its controls can add in HORIZON cycles at full effect, the largest
      one-step increment over the rest of the range times HORIZON (5 degrees a cycle
      for the rover's turn: 180 degrees)."""
    movable, free, roots = changeable(kb, library)
    landmarks = _landmarks(target.concept, library)
    slots: dict[str, tuple[str, str]] = {}  # variable -> the (type, attribute) it reads
    box: dict[str, tuple[float, float]] = {}
    for p in retrieval.elements:
        for slot in p.slots:
            if slot.attr == "id" or not isinstance(slot.value, ast.Var):
                continue
            value = env.get(slot.value.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                continue
            slots[slot.value.name] = (p.type, slot.attr)
            box[slot.value.name] = (float(value), float(value))
    fixed = {v: b[0] for v, b in box.items() if slots[v] not in movable}
    stops = _stops(retrieval, fixed, library)
    for var, key in slots.items():
        if key not in movable:
            continue
        marks = [m if isinstance(m, float) else fixed.get(m) for m in landmarks.get(var, ())]
        points = [box[var][0], 0.0, *(m for m in marks if m is not None), *roots.get(key, ()), *stops.get(var, ())]
        box[var] = (min(points), max(points))
    narrow = dict(box)
    spans: dict[tuple[str, str], tuple[float, float]] = {}  # (type, attribute) -> its narrow span
    for var, key in slots.items():
        lo, hi = narrow[var]
        spans[key] = (min(lo, spans.get(key, (lo, hi))[0]), max(hi, spans.get(key, (lo, hi))[1]))
    for var, key in slots.items():
        reach = max((_reach(step, reads, spans, library) for step, reads in free.get(key, ())), default=0.0)
        if reach > 0.0:
            lo, hi = narrow[var]
            box[var] = (lo - HORIZON * reach, hi + HORIZON * reach)
    return box


def _stops(retrieval: Retrieval, fixed: dict[str, float], library: FunctionLibrary) -> dict[str, list[float]]:
    """Where a retrieved increment vanishes with its control at either extreme, once the
    attributes nothing changes are put in: water fed from a header tank at
    ``(* 0.1 ?u (- ?a ?l))`` stops rising at the header's level ?a."""
    out: dict[str, list[float]] = {}
    known = {v: ast.Num(x) for v, x in fixed.items()}
    for inst in retrieval.instances:
        for var, delta in inst.increments:
            for cvar, control in inst.controls:
                for u in (control.max, -control.max):
                    at = {**known, **{v: ast.Num(u if v == cvar else 0.0) for v, _c in inst.controls}}
                    step = algebra.substitute(delta, at)
                    root = _linear_root(step, var, library)
                    found = [root] if root is not None else _piece_roots(step, var, library)
                    if found:
                        out.setdefault(var, []).extend(found)
    return out


def _piece_roots(expr: ast.Expr, var: str | None, library: FunctionLibrary) -> list[float]:
    """Where expr, a function of var alone whose unclipped reading has no root, is 0:
    the roots of its linear pieces (`algebra.pieces`) at which expr itself vanishes. A
    gate clamped to [0, 1] by its own increment, ``(- (min 1 (max 0 (+ ?o 0.2))) ?o)``,
    stops at 1 (docs/learning.md, "The reachable range")."""
    if var is None or free_vars(expr) != {var}:
        return []
    whole = compile_expr(expr, library)
    roots = []
    for piece in algebra.pieces(expr):
        found = linear_in(piece, var, library)
        if found is None or found.root is None or not math.isfinite(found.root):
            continue
        value = _safe(whole, {var: found.root})
        if value is not None and abs(value) <= EPS and found.root not in roots:
            roots.append(found.root)
    return roots


def _reach(step: ast.Expr, reads: dict[str, tuple[str, str]], spans, library: FunctionLibrary) -> float:
    """The largest size of one free step (a process's increment with its control at an
    extreme), over the spans of the attributes it reads; 0 when one is not in the
    range (the analysis does not see it, so it cannot say)."""
    box = {}
    for var in free_vars(step):
        if reads.get(var) not in spans:
            return 0.0
        box[var] = spans[reads[var]]
    reach = maximise(compile_expr(ast.Call("abs", (step,)), library), box, {v: b[0] for v, b in box.items()})
    return reach if math.isfinite(reach) else 0.0


def changeable(kb: KnowledgeBase, library: FunctionLibrary):
    """(type, attribute) pairs some process changes; for those a control drives freely
    (at a rate that does not read the attribute), the steps it takes with the control at
    either extreme and every other control at rest, with the (type, attribute) each of
    their variables reads; and the values where an increment that reads only its own
    attribute vanishes. A function of the knowledge alone, so kept by it (`cache`);
    read only."""
    # the library adds only the target's own functions, which no process calls
    return _CHANGEABLE.get(kb.content_key(), lambda: _changeable(kb, library))


_CHANGEABLE = cache.cache()
_LANDMARKS = cache.cache()


def _changeable(kb: KnowledgeBase, library: FunctionLibrary):
    changeable: set[tuple[str, str]] = set()
    free: dict[tuple[str, str], list[tuple[ast.Expr, dict[str, tuple[str, str]]]]] = {}
    roots: dict[tuple[str, str], list[float]] = {}
    for process in kb.processes.values():
        own: dict[tuple[str, str], str] = {}
        reads: dict[str, tuple[str, str]] = {}
        ctl_max: dict[str, float] = {}
        for p in process.elements:
            ident = p.get("id")
            for slot in p.slots:
                if isinstance(slot.value, ast.Var) and isinstance(ident, ast.Var):
                    own[(ident.name, slot.attr)] = slot.value.name
                    reads.setdefault(slot.value.name, (p.type, slot.attr))
                    bound = kb.control_max(p.type, slot.attr)
                    if bound is not None:
                        ctl_max[slot.value.name] = bound
        types = {p.get("id").name: p.type for p in process.elements if isinstance(p.get("id"), ast.Var)}
        defs = algebra.bind_defs(process.binds)
        for change in process.changes:
            ident = change.get("id")
            if not isinstance(ident, ast.Var):
                continue
            etype = types.get(ident.name, change.type)
            for slot in change.slots:
                if slot.attr == "id":
                    continue
                key = (etype, slot.attr)
                changeable.add(key)
                expr = algebra.substitute(slot.value, defs)
                self_var = own.get((ident.name, slot.attr))
                for c, bound in ctl_max.items():
                    rate = algebra.fold(
                        ast.Call(
                            "-",
                            (algebra.substitute(expr, {c: ast.Num(1.0)}), algebra.substitute(expr, {c: ast.Num(0.0)})),
                        )
                    )
                    for u in (bound, -bound):
                        at = algebra.substitute(expr, {k: ast.Num(u if k == c else 0.0) for k in ctl_max})
                        if c in free_vars(expr) and self_var not in free_vars(rate) and rate != ast.Num(0.0):
                            free.setdefault(key, []).append((algebra.fold(at), reads))
                        at_u = algebra.substitute(expr, {c: ast.Num(u)})
                        root = _common_root(at_u, self_var, library)
                        found = [root] if root is not None else _piece_roots(at_u, self_var, library)
                        if found:
                            roots.setdefault(key, []).extend(found)
    return changeable, free, roots


def _common_root(expr: ast.Expr, var: str | None, library: FunctionLibrary) -> float | None:
    """Where expr, linear in var, crosses 0 whatever the other variables it reads: a
    hatch that swings open as far as its latch is released, ``(* 0.25 ?r (- 1 ?o))``,
    stops at 1 for every ?r > 0 (a gate behind a gate); a root that moves with them,
    such as ?a / ?b, is no landmark."""
    if var is None or var not in free_vars(expr):
        return None
    found = linear_in(algebra.unclipped(expr), var, library)
    return None if found is None else found.root


def _linear_root(expr: ast.Expr, var: str | None, library: FunctionLibrary) -> float | None:
    """Where expr, a function of var alone, crosses 0 if it is linear in var once its
    clips are off (feeding ``(max 0.0 (- 11.2 ?l))`` stops at 11.2)."""
    if var is None or free_vars(expr) != {var}:
        return None
    found = linear_in(algebra.unclipped(expr), var, library)
    return None if found is None else found.root


@dataclass(frozen=True, slots=True)
class Linear:
    """An expression that is exactly slope x var + intercept (`linear_in`)."""

    slope: float | None  # when it is a constant, whatever the other variables
    root: float | None  # where it crosses 0, when that is the same whatever the others


def linear_in(expr: ast.Expr, var: str, library: FunctionLibrary) -> Linear | None:
    """Whether expr is linear in var, decided exactly by expanding it as a polynomial
    (`algebra.linear`; user functions read through their bodies), with its slope and
    root when those are constants; None when it is not linear (or var has no effect)."""
    found = algebra.linear(expr, var, library.forms)
    if found is None:
        return None
    slope, intercept = found
    if algebra.constant(slope, EPS) == 0.0:
        return None  # var has no effect
    r = algebra.ratio(intercept, slope) if intercept else 0.0
    return Linear(algebra.constant(slope), None if r is None else -r + 0.0)  # + 0.0: no -0.0


def _landmarks(concept: ast.Concept, library: FunctionLibrary) -> dict[str, list[float | str]]:
    """What the concept's veracity (through its binds and the user functions it calls)
    compares a variable with: constants, and other variables (a set-point), by name.
    Kept by the concept and the functions it calls (`cache`); read only."""
    reads = (concept.veracity, *(b.expr for b in concept.binds)) if concept.veracity is not None else ()
    key = (concept, tuple(interval.functions_read(e, library) for e in reads))
    return _LANDMARKS.get(key, lambda: _landmarks_of(concept, library))


def _landmarks_of(concept: ast.Concept, library: FunctionLibrary) -> dict[str, list[float | str]]:
    out: dict[str, list[float | str]] = {}
    expr = algebra.inline_binds(concept.veracity, concept.binds) if concept.veracity is not None else None

    def walk(e, depth: int = 0) -> None:
        match e:
            case ast.Call(op=op, args=(ast.Var(name=n), ast.Num(value=v))) if op in _COMPARE:
                out.setdefault(n, []).append(float(v))
            case ast.Call(op=op, args=(ast.Num(value=v), ast.Var(name=n))) if op in _COMPARE:
                out.setdefault(n, []).append(float(v))
            case ast.Call(op=op, args=(ast.Var(name=a), ast.Var(name=b))) if op in _COMPARE or op == "-":
                out.setdefault(a, []).append(b)
                out.setdefault(b, []).append(a)
            case ast.Call(op=op, args=args) if op in library.forms and depth < _DEPTH:
                fn = library.forms[op]
                walk(algebra.substitute(fn.body, dict(zip(fn.params, args, strict=False))), depth + 1)
            case ast.Call(args=args):
                for a in args:
                    walk(a, depth)
            case ast.Cond(clauses=cs):
                for c in cs:
                    walk(c.test, depth)
                    walk(c.value, depth)

    walk(expr)
    return out


_COMPARE = {"<", "<=", ">", ">=", "="}
_DEPTH = 8  # user functions calling user functions: how deep landmarks are sought


# ---------------------------------------------------------------- maximisation


def maximise(fn, box: dict[str, tuple[float, float]], env: dict) -> float:
    """The largest value of fn over the box (other variables as in env), as found by
    `bound`: a value fn takes at a point of the box, within GAP of the proven bound
    unless the budget ran out. Faults (a square root of a negative) count as no value."""
    return bound(fn, box, env)[0]


def bound(fn, box: dict[str, tuple[float, float]], env: dict, budget: int | None = None) -> tuple[float, float]:
    """`search`, remembered: a learner call asks for the same expression over the same
    box more than once (a gain with no drift is both the marginal and the full gain)."""
    try:
        key = (fn.expr, interval.functions_read(fn.expr, fn.library), tuple(sorted(box.items())), budget)
        key += (tuple(sorted(env.items())),)
        hash(key)
    except TypeError:  # an unhashable value in the state: nothing to remember by
        return search(fn, box, env, budget)
    if key not in _BOUNDS:
        if len(_BOUNDS) >= BOUNDS_KEPT:
            _BOUNDS.pop(next(iter(_BOUNDS)))
        _BOUNDS[key] = search(fn, box, env, budget)
    return _BOUNDS[key]


_BOUNDS: dict[tuple, tuple[float, float]] = {}
BOUNDS_KEPT = 256


def search(fn, box: dict[str, tuple[float, float]], env: dict, budget: int | None = None) -> tuple[float, float]:
    """(lower, upper): the best value of fn found at a point of the box, and a proven
    bound on its value over the whole box (docs/learning.md, "Deciding on expressions").

    Branch and bound: interval enclosures (`interval.py`) bound each box from above,
    narrowed by the mean-value form where the gradient is known, and a box on which fn
    is monotone in a variable shrinks to the face where it is largest; the point at
    each box's centre, and local ascent from the current state, the point nearest 0
    and the centre, bound the maximum from below. The box with the largest upper
    bound is split, across the variable that moves fn most, until the bounds are
    within GAP of each other and settle whether the maximum exceeds EPS, or `budget`
    boxes are split (then `upper` is still a bound, only a looser one). The budget,
    unless given, is WORK over the expression's size, within BOXES: the same time for
    a short expression and a long one."""
    moving = [v for v, (lo, hi) in box.items() if hi > lo]
    base = {**env, **{v: min(max(float(env[v]), lo), hi) for v, (lo, hi) in box.items()}}
    best, arg = -math.inf, base
    for start in (
        base,
        {**base, **{v: min(max(0.0, box[v][0]), box[v][1]) for v in moving}},
        {**base, **{v: (box[v][0] + box[v][1]) / 2 for v in moving}},
    ):
        value, point = _ascend(fn, start, moving, box)
        if value > best:
            best, arg = value, point
    if not moving:  # one point: its value is the answer
        return best, best
    tree = interval.enclosure(fn.expr, fn.library)
    if budget is None:
        budget = min(max(WORK // interval.size(fn.expr, fn.library), BOXES[0]), BOXES[1])
    root = tuple(box[v] for v in moving)
    search = _Search(fn, tree, moving, base, root)
    up, root, grad, _, _ = search.upper(root)
    heap = [(-up, 0, root, grad)]
    pruned = -math.inf  # the largest upper bound of a box given up as no better than best
    found = best
    for count in range(budget):
        if not heap or _settled(best, -heap[0][0]):
            break
        top, _, b, g = heapq.heappop(heap)
        halves = search.split(b, g)
        if not halves:  # as narrow as floats go: its bound stands
            pruned = max(pruned, -top)
        for half in halves:
            u, half, hg, centre, value = search.upper(half)
            if value > best:
                best, arg = value, centre
            if u <= _enough(best):
                pruned = max(pruned, u)
            else:
                heapq.heappush(heap, (-u, 2 * count + len(heap), half, hg))
    if best > found:  # polish the point branch and bound found
        best = max(best, _ascend(fn, arg, moving, box)[0])
    upper = max(best, pruned, -heap[0][0] if heap else -math.inf)
    return best, upper


def _enough(best: float) -> float:
    """The upper bound that settles a maximisation whose best value found is best:
    within GAP of it, and at most EPS when best is (so "nothing gains" is proven)."""
    if best <= EPS:
        return EPS
    return best + GAP * abs(best) if math.isfinite(best) else best


def _settled(best: float, upper: float) -> bool:
    return upper <= _enough(best)


class _Search:
    """Bounds of fn over boxes (tuples of intervals over the moving variables)."""

    def __init__(self, fn, tree, moving: list[str], base: dict, root: tuple) -> None:
        self.fn = fn
        self.tree = tree
        self.moving = moving
        self.base = base
        self.widths = [hi - lo for lo, hi in root]
        n = len(moving)
        self.units = [tuple((1.0, 1.0) if j == i else interval.ZERO for j in range(n)) for i in range(n)]
        self.fixed = {k: (interval.point(v), ()) for k, v in base.items()}

    def enclose(self, b: tuple):
        env = dict(self.fixed)
        for i, var in enumerate(self.moving):
            env[var] = (b[i], self.units[i])
        value, grad = self.tree(env)
        return interval.number(value) if value is not None else None, grad

    def upper(self, b: tuple) -> tuple[float, tuple, object, dict, float]:
        """An upper bound of fn over b; the box b shrinks to (where fn is monotone in
        a variable, the face where it is largest); fn's gradient over it; its centre
        and fn's value there (-inf where fn has none)."""
        value, grad = self.enclose(b)
        if grad:
            faces = tuple(
                (x[1], x[1]) if g[0] >= 0.0 else ((x[0], x[0]) if g[1] <= 0.0 else x)
                for x, g in zip(b, grad, strict=True)
            )
            if faces != b:
                b = faces
                value, grad = self.enclose(b)
        mid = [0.5 * (lo + hi) for lo, hi in b]
        centre = {**self.base, **dict(zip(self.moving, mid, strict=True))}
        at = _value(self.fn, centre)
        if value is None:
            return -math.inf, b, grad, centre, at  # no point of b has a value
        up = value[1]
        if grad and at > -math.inf:
            # the mean-value form fn(c) + grad . (b - c), around the float value at the
            # centre widened by ROUNDING
            mean = at + ROUNDING * (1.0 + abs(at))
            for (lo, hi), c, g in zip(b, mid, grad, strict=True):
                mean = math.nextafter(mean + interval.mul(g, (lo - c, hi - c))[1], math.inf)
            up = min(up, mean)
        return up, b, grad, centre, at

    def split(self, b: tuple, grad) -> list[tuple]:
        """b halved across the variable along which fn may change most: width times
        the largest slope, the widest relative to the root box where that is unknown
        or unbounded (a square root's slope at 0)."""
        rel = [(hi - lo) / w for (lo, hi), w in zip(b, self.widths, strict=True)]
        score = rel
        if grad:
            change = [(hi - lo) * max(-g[0], g[1]) for (lo, hi), g in zip(b, grad, strict=True)]
            if all(map(math.isfinite, change)) and max(change) > 0.0:
                score = change
            elif any(c == math.inf for c in change):
                score = [r if c == math.inf else 0.0 for r, c in zip(rel, change, strict=True)]
        i = max(range(len(b)), key=lambda k: (score[k], rel[k]))
        lo, hi = b[i]
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            return []  # as narrow as floats go
        return [b[:i] + ((lo, mid),) + b[i + 1 :], b[:i] + ((mid, hi),) + b[i + 1 :]]


def _ascend(fn, start: dict, moving: list[str], box: dict) -> tuple[float, dict]:
    """Coordinate ascent from start, one grid-and-golden line search per variable."""
    x = dict(start)
    fx = _value(fn, x)
    for _round in range(4):
        improved = False
        for var in moving:
            lo, hi = box[var]
            v, arg = _line(fn, x, var, lo, hi)
            if v > fx + 1e-15:
                fx, x[var], improved = v, arg, True
        if not improved:
            break
    return fx, x


def _line(fn, x: dict, var: str, lo: float, hi: float) -> tuple[float, float]:
    step = (hi - lo) / GRID
    grid = [lo + step * k for k in range(GRID + 1)] + [x[var]]
    if lo <= 0.0 <= hi:
        grid.append(0.0)
    value = _along(fn, dict(x), var)

    scored = [(value(p), p) for p in grid]
    v, g = max(scored)
    a, b = max(lo, g - step), min(hi, g + step)
    ratio = (math.sqrt(5) - 1) / 2
    for _ in range(30):  # golden section inside the best cell
        c, d = b - ratio * (b - a), a + ratio * (b - a)
        fc, fd = value(c), value(d)
        # on a tie (a plateau beside a narrow peak) keep the side holding the best point
        if fc > fd or (fc == fd and g <= d):
            b = d
        else:
            a = c
    mid = (a + b) / 2
    vm = value(mid)
    return (vm, mid) if vm > v else (v, g)


def _along(fn, at: dict, var: str) -> Callable[[float], float]:
    """p -> fn's value at `at` with var = p, as `_value` gives it: one point moved along
    var (fn keeps nothing of the mapping it reads). A line search asks about a hundred
    times, so for a compiled expression `_value` and `Compiled.quiet` are inlined."""
    if fn.__class__ is not Compiled:

        def value(p: float) -> float:
            at[var] = p
            return _value(fn, at)

        return value
    f = fn._fn or fn.fn
    finite, inf = math.isfinite, -math.inf

    def compiled(p: float) -> float:
        at[var] = p
        try:
            v = f(at)
        except FAULTS:
            return inf
        if v.__class__ is not float:
            if not isinstance(v, (int, float)) or isinstance(v, bool):
                return inf
            v = float(v)
        return v if finite(v) else inf

    return compiled


def _value(fn, env: dict) -> float:
    """fn's value at env, -inf where it has none (a fault, NaN, an infinity, no number),
    as `_safe` counts it. A maximisation asks thousands of times, so a compiled
    expression's own function is called: its wrapper (`Compiled.__call__`) would walk
    the expression again on a fault, to report where, only for the report to be dropped."""
    if fn.__class__ is not Compiled:
        v = _safe(fn, env)
        return v if v is not None and math.isfinite(v) else -math.inf
    v = fn.quiet(env)  # None where Compiled would raise a RuntimeFault, which _safe drops
    if v.__class__ is not float:
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            return -math.inf
        v = float(v)
    return v if math.isfinite(v) else -math.inf  # NaN too: Compiled reports it as a fault


def _safe(fn, env: dict) -> float | None:
    try:
        v = fn(env)
    except (PugError, ArithmeticError, ValueError, TypeError):
        return None
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def _round6(x: float) -> float:
    """x to six significant digits, for readable learned knowledge (0.01, not
    0.009999999999999981)."""
    return float(f"{x:.6g}")


def resolution(umax: float) -> float:
    """The smallest gain an affordance graded against ?umax can tell from none: ?umax
    is kept to six significant digits (`_round6`), so half a unit of its sixth digit
    (5e-07 for 0.6). Where drift balances the executed step (`Gains.balanced`), a gain
    at or below this is no help: the step only holds the balance, and approaching it
    the gain falls geometrically to float noise (docs/learning.md, section 2)."""
    return float(f"{0.5 * 10.0 ** (math.floor(math.log10(umax)) - 5):.1g}")
