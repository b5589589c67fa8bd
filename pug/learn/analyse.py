"""Stage 3 of learning, control analysis (paper §4.2 steps 8-9, §4.3, §4.4).

For each control C of the retrieved processes and each sign S, three expressions in
the merged elements' variables, built by substituting the processes' summed increments
into the target's core (§4.3, §4.5):

* the *full* gain: core after one step with C = S x M, other controls at rest, minus
  core now (processes driven by no control, such as drift, still run);
* the *marginal* gain: the full gain minus the gain of the step with C at rest too,
  i.e. what the control itself contributes;
* the *executed* gain: as the full gain with C = S x M x (1 - V), the step a skill
  actually takes while its target has veracity V (§3.1).

Whether and which way a control can help is decided on these expressions over the
*reachable range* of their variables (`ranges`), not over a few probe states: the
largest marginal gain of each sign is found by maximising the expression over that
box (`maximise`). A control whose gain is 0 in the current state (a gate that is
closed) is still learned when its gain is positive somewhere in the range. The same
maximum of the full gain is ?umax, the affordance's bound (docs/learning.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pug import algebra
from pug.errors import PugError
from pug.expr import FunctionLibrary, compile_expr
from pug.learn.retrieve import Control, Retrieval
from pug.learn.target import Target
from pug.memory import KnowledgeBase
from pug.scope import free_vars
from pug.syntax import ast

EPS = 1e-9
SAME_BEST = 0.01  # best gains this close (relatively) count as equal: the current state decides
WIDE = 360.0  # how far a freely driven attribute can be pushed either way (units of the attribute)
GRID = 32  # cells per coordinate in one sweep of the maximiser


@dataclass(frozen=True, slots=True)
class Gains:
    """The gain expressions of one control and sign."""

    control: Control
    sign: float
    now: ast.Expr  # the target's core now
    full_next: ast.Expr  # the core after a full-effect step
    exec_next: ast.Expr  # the core after the executed step S x M x (1 - V)
    marginal: ast.Expr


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
            if inst.controls and not inst.drives(control):
                continue  # driven only by other controls, which rest
            ctl = {v: (value if c == control and value is not None else ast.Num(0.0)) for v, c in inst.controls}
            driven |= inst.drives(control)
            for var, delta in inst.increments:
                mapping.setdefault(var, []).append(algebra.fold(algebra.substitute(delta, ctl)))
        nxt = {v: algebra.fold(ast.Call("+", (ast.Var(v), *ds))) for v, ds in mapping.items()}
        return algebra.substitute(target.core, nxt), driven

    full, driven = next_core(ast.Num(sign * control.max))
    if not driven:
        return None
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
    )


def choose(
    kb: KnowledgeBase,
    target: Target,
    retrieval: Retrieval,
    control: Control,
    env: dict,
    known: set[float],
) -> Choice | str:
    """The sign to learn for `control` (skipping signs in `known`), or why none.

    The sign whose marginal gain is larger somewhere in the reachable range; when both
    are about equal (a turn, by symmetry; heating vs cooling) the one that helps more
    in the current state, then +. A sign already learned never blocks the other: that
    one is learned as soon as the state calls for it (it helps now)."""
    library = FunctionLibrary({**kb.functions, **{f.name: f for f in target.functions}})
    box = ranges(kb, target, retrieval, env)
    by_sign: dict[float, tuple[Gains, float, float, float]] = {}
    for sign in (1.0, -1.0):
        g = gains(target, retrieval, control, sign)
        if g is None:
            return "it drives no process that changes what the target reads"
        marginal = compile_expr(g.marginal, library)
        executed = _diff(g.exec_next, g.now, library)
        best = maximise(marginal, box, env)
        now_m = _safe(marginal, env)
        now_e = _safe(executed, env)
        by_sign[sign] = (g, best, now_m if now_m is not None else 0.0, now_e if now_e is not None else 0.0)
    (_, best_p, now_p, _), (_, best_m, now_m, _) = by_sign[1.0], by_sign[-1.0]
    if max(best_p, best_m) <= EPS:
        return "neither sign raises it anywhere in the reachable range"
    if abs(best_p - best_m) > SAME_BEST * max(abs(best_p), abs(best_m)):
        order = [1.0, -1.0] if best_p > best_m else [-1.0, 1.0]
    else:
        order = [1.0, -1.0] if now_p >= now_m else [-1.0, 1.0]
    first, second = order
    if first not in known:
        sign = first
    elif second not in known and by_sign[second][1] > EPS and by_sign[second][3] > EPS:
        sign = second
    else:
        return "already learned"
    g = by_sign[sign][0]
    full = _diff(g.full_next, g.now, library)
    umax = maximise(full, box, env)
    if umax <= EPS:
        return "its full step never raises the target in the reachable range"
    return Choice(g, _round6(umax), by_sign[sign][3] > EPS)


def _diff(a: ast.Expr, b: ast.Expr, library: FunctionLibrary):
    return compile_expr(ast.Call("-", (a, b)), library)


# ---------------------------------------------------------------- the reachable range


def ranges(kb: KnowledgeBase, target: Target, retrieval: Retrieval, env: dict) -> dict[str, tuple[float, float]]:
    """variable -> [lo, hi] it can reach (docs/learning.md, "The bound ?umax"):

    * an attribute no process changes stays where it is;
    * one some process changes spans its current value, 0, every constant the
      target's veracity compares it with, and where its own increment vanishes with
      the control at either extreme (a valve cranked open stops at 1: ``(* 0.2 ?k (- 1
      ?o))``), when that increment reads nothing else;
    * one a control drives at a rate that does not depend on it (a turn changing an
      angle, a force moving a cart) can be pushed anywhere: the span is widened by
      WIDE either way."""
    changeable, free, roots = _changeable(kb)
    landmarks = _landmarks(target.concept)
    box: dict[str, tuple[float, float]] = {}
    for p in retrieval.elements:
        for slot in p.slots:
            if slot.attr == "id" or not isinstance(slot.value, ast.Var):
                continue
            var = slot.value.name
            value = env.get(var)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                continue
            value = float(value)
            if (p.type, slot.attr) not in changeable:
                box[var] = (value, value)
                continue
            points = [value, 0.0, *landmarks.get(var, ()), *roots.get((p.type, slot.attr), ())]
            lo, hi = min(points), max(points)
            if (p.type, slot.attr) in free:
                lo, hi = lo - WIDE, hi + WIDE
            box[var] = (lo, hi)
    return box


def _changeable(kb: KnowledgeBase):
    """(type, attribute) pairs some process changes, those a control drives freely, and
    the values where an increment that reads only its own attribute vanishes."""
    changeable: set[tuple[str, str]] = set()
    free: set[tuple[str, str]] = set()
    roots: dict[tuple[str, str], list[float]] = {}
    library = FunctionLibrary(kb.functions)
    for process in kb.processes.values():
        own: dict[tuple[str, str], str] = {}
        ctl_vars = []
        for p in process.elements:
            ident = p.get("id")
            for slot in p.slots:
                if isinstance(slot.value, ast.Var) and isinstance(ident, ast.Var):
                    own[(ident.name, slot.attr)] = slot.value.name
                    if kb.control_max(p.type, slot.attr) is not None:
                        ctl_vars.append(slot.value.name)
        types = {p.get("id").name: p.type for p in process.elements if isinstance(p.get("id"), ast.Var)}
        defs: dict[str, ast.Expr] = {}
        for b in process.binds:
            defs[b.var] = algebra.substitute(b.expr, defs)
        for change in process.changes:
            ident = change.get("id")
            if not isinstance(ident, ast.Var):
                continue
            etype = types.get(ident.name, change.type)
            for slot in change.slots:
                if slot.attr == "id":
                    continue
                changeable.add((etype, slot.attr))
                expr = algebra.substitute(slot.value, defs)
                self_var = own.get((ident.name, slot.attr))
                for c in ctl_vars:
                    rate = algebra.fold(
                        ast.Call(
                            "-",
                            (algebra.substitute(expr, {c: ast.Num(1.0)}), algebra.substitute(expr, {c: ast.Num(0.0)})),
                        )
                    )
                    if c in free_vars(expr) and self_var not in free_vars(rate) and rate != ast.Num(0.0):
                        free.add((etype, slot.attr))
                    bound = next(
                        (
                            kb.control_max(q.type, s.attr)
                            for q in process.elements
                            for s in q.slots
                            if s.value == ast.Var(c)
                        ),
                        None,
                    )
                    for u in (bound, -bound) if bound else ():
                        root = _linear_root(algebra.substitute(expr, {c: ast.Num(u)}), self_var, library)
                        if root is not None:
                            roots.setdefault((etype, slot.attr), []).append(root)
    return changeable, free, roots


def _linear_root(expr: ast.Expr, var: str | None, library: FunctionLibrary) -> float | None:
    """Where expr, a function of var alone, crosses 0 if it is linear in var."""
    if var is None or free_vars(expr) != {var}:
        return None
    fn = compile_expr(expr, library)
    e0, e1, e2 = (_safe(fn, {var: x}) for x in (0.0, 1.0, 2.0))
    if e0 is None or e1 is None or e2 is None or abs(e1 - e0) < EPS or abs((e2 - e1) - (e1 - e0)) > 1e-9:
        return None
    return -e0 / (e1 - e0)


def _landmarks(concept: ast.Concept) -> dict[str, list[float]]:
    """Constants the concept's veracity compares a variable with, through its binds."""
    out: dict[str, list[float]] = {}
    expr = algebra.inline_binds(concept.veracity, concept.binds) if concept.veracity is not None else None

    def walk(e) -> None:
        match e:
            case ast.Call(op=op, args=(ast.Var(name=n), ast.Num(value=v))) if op in _COMPARE:
                out.setdefault(n, []).append(float(v))
            case ast.Call(op=op, args=(ast.Num(value=v), ast.Var(name=n))) if op in _COMPARE:
                out.setdefault(n, []).append(float(v))
            case ast.Call(args=args):
                for a in args:
                    walk(a)
            case ast.Cond(clauses=cs):
                for c in cs:
                    walk(c.test)
                    walk(c.value)

    walk(expr)
    return out


_COMPARE = {"<", "<=", ">", ">=", "="}


# ---------------------------------------------------------------- maximisation


def maximise(fn, box: dict[str, tuple[float, float]], env: dict) -> float:
    """The largest value of fn over the box (other variables as in env): coordinate
    ascent on a grid with golden-section refinement, from three starting points (the
    current state clipped to the box, every variable at the box point nearest 0, the
    box's centre). Faults (a square root of a negative) count as no value."""
    moving = {v: b for v, b in box.items() if b[1] > b[0]}
    base = {**env, **{v: min(max(float(env[v]), lo), hi) for v, (lo, hi) in box.items()}}
    starts = [
        base,
        {**base, **{v: min(max(0.0, lo), hi) for v, (lo, hi) in moving.items()}},
        {**base, **{v: (lo + hi) / 2 for v, (lo, hi) in moving.items()}},
    ]
    best = -math.inf
    for start in starts:
        x = dict(start)
        fx = _value(fn, x)
        for _round in range(4):
            improved = False
            for var, (lo, hi) in moving.items():
                v, arg = _line(fn, x, var, lo, hi)
                if v > fx + 1e-15:
                    fx, x[var], improved = v, arg, True
            if not improved:
                break
        best = max(best, fx)
    return best


def _line(fn, x: dict, var: str, lo: float, hi: float) -> tuple[float, float]:
    step = (hi - lo) / GRID
    grid = [lo + step * k for k in range(GRID + 1)] + [x[var]]
    if lo <= 0.0 <= hi:
        grid.append(0.0)
    scored = [(_value(fn, {**x, var: g}), g) for g in grid]
    v, g = max(scored)
    a, b = max(lo, g - step), min(hi, g + step)
    ratio = (math.sqrt(5) - 1) / 2
    for _ in range(30):  # golden section inside the best cell
        c, d = b - ratio * (b - a), a + ratio * (b - a)
        if _value(fn, {**x, var: c}) >= _value(fn, {**x, var: d}):
            b = d
        else:
            a = c
    mid = (a + b) / 2
    vm = _value(fn, {**x, var: mid})
    return (vm, mid) if vm > v else (v, g)


def _value(fn, env: dict) -> float:
    v = _safe(fn, env)
    return v if v is not None and math.isfinite(v) else -math.inf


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
