"""Symbolic work on expressions for the learner: substitution, renaming, inlining
binds, constant folding, and the *graded core* of a veracity expression.

The graded core (docs/semantics.md, §4.3): a veracity such as
``(cond ((> ?b 10) 0) ((<= ?b 0) 1) (t (/ (- 10 ?b) 10)))`` is a clipped version of one
graded expression, here ``(/ (- 10 ?b) 10)``. Progress toward a concept is measured on
that core, so a step can count as progress even where the veracity itself is clipped
at 0 (the paper's turn-and-approach needs exactly this: the move skill's affordance is 0
at 90 degrees, yet turning makes progress toward it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from pug.expr import FUNCTIONS, FunctionLibrary, compile_expr
from pug.scope import free_vars
from pug.syntax import ast


def substitute(e: ast.Expr, mapping: Mapping[str, ast.Expr]) -> ast.Expr:
    """Replace variables by expressions (simultaneously)."""
    match e:
        case ast.Var(name=n):
            return mapping.get(n, e)
        case ast.Call(op=op, args=args):
            return ast.Call(op, tuple(substitute(a, mapping) for a in args))
        case ast.Cond(clauses=cs):
            return ast.Cond(
                tuple(ast.CondClause(substitute(c.test, mapping), substitute(c.value, mapping)) for c in cs)
            )
    return e


def rename_value(v: ast.Value, names: Mapping[str, str]) -> ast.Value:
    if isinstance(v, ast.Tuple):
        return ast.Tuple(tuple(rename_value(i, names) for i in v.items))
    return substitute(v, {k: ast.Var(n) for k, n in names.items()})


def rename_pattern(p: ast.Pattern, names: Mapping[str, str]) -> ast.Pattern:
    return ast.Pattern(p.type, tuple(ast.Slot(s.attr, rename_value(s.value, names)) for s in p.slots))


def rename_condition(c: ast.Condition, names: Mapping[str, str]) -> ast.Condition:
    if isinstance(c, ast.Not):
        return ast.Not(rename_pattern(c.pattern, names))
    return rename_pattern(c, names)


def bind_defs(binds: tuple[ast.Bind, ...], seed: Mapping[str, ast.Expr] | None = None) -> dict[str, ast.Expr]:
    """Every bound variable -> its definition with earlier binds inlined, starting from
    `seed` (names already given, such as a process's unified element variables)."""
    defs: dict[str, ast.Expr] = dict(seed or {})
    for b in binds:
        defs[b.var] = substitute(b.expr, defs)
    return defs


def inline_binds(e: ast.Expr, binds: tuple[ast.Bind, ...]) -> ast.Expr:
    """The expression with every bound variable replaced by its (inlined) definition."""
    return substitute(e, bind_defs(binds))


def is_constant(e: ast.Expr) -> bool:
    match e:
        case ast.Num() | ast.Str():
            return True
        case ast.Sym(name=n):
            return not n.startswith("$")
        case ast.Call(op=op, args=args):
            return (op in FUNCTIONS or op in _ARITH) and all(is_constant(a) for a in args)
    return False


_ARITH = {"+", "-", "*", "/"}
_TESTS = _ARITH | {"<", "<=", ">", ">=", "=", "and", "or", "not"}


def graded_core(e: ast.Expr, functions: Mapping[str, ast.Function] | None = None) -> ast.Expr:
    """The graded expression a veracity clips (see module docstring). A call of a user
    function on the way down is read through its body (`functions`): a clip written
    inside a function, ``(function *comfort (?c ?w) (max 0 (- 1 ...)))``, is still a clip."""
    functions = functions or {}
    match e:
        case ast.Call(op="if", args=(_, _, _)):
            return graded_core(as_cond(e), functions)
        case ast.Cond(clauses=cs):
            graded = [i for i, c in enumerate(cs) if not is_constant(c.value)]
            if len(graded) == 1:
                return graded_core(cs[graded[0]].value, functions)
            if graded:
                return _pieces_core(cs, graded)
            return e
        case ast.Call(op="min" | "max", args=args):
            graded = [a for a in args if not is_constant(a)]
            if len(graded) == 1:
                return graded_core(graded[0], functions)
        case ast.Call(op="clamp", args=args):
            return graded_core(args[0], functions)
        case ast.Call(op=op, args=args) if op in functions and len(args) == len(functions[op].params):
            fn = functions[op]
            inner = graded_core(fn.body, {k: f for k, f in functions.items() if k != op})  # no recursion
            if inner != fn.body:
                return substitute(inner, dict(zip(fn.params, args, strict=True)))
    return e


def as_cond(e: ast.Expr) -> ast.Expr:
    """``(if A x (if B y z))`` as the cond it means, ``(cond (A x) (B y) (t z))``: a user
    may write a clipped veracity either way."""
    clauses = []
    while isinstance(e, ast.Call) and e.op == "if" and len(e.args) == 3:
        clauses.append(ast.CondClause(e.args[0], e.args[1]))
        e = e.args[2]
    return ast.Cond((*clauses, ast.CondClause(ast.Sym("t"), e))) if clauses else e


def _pieces_core(cs: tuple[ast.CondClause, ...], graded: list[int]) -> ast.Cond:
    """The core of a veracity graded in several pieces (a band from 37 to 38 rising
    from 33 and falling to 42): each piece kept where it stands, and a floor (a
    constant 0 or less) carried on by the piece next to it, the one before it or, for a
    leading floor, the one after (they meet at 0, so the core is continuous). Taking any
    one piece for the whole would reverse the sign on the other side of the band; a
    plateau at the top stays, as the goal's own region."""
    out = []
    for i, c in enumerate(cs):
        value = c.value
        floor = fold(value) if i not in graded else None
        if isinstance(floor, ast.Num) and floor.value <= 0.0:
            # the piece that meets the floor where its test flips, when that can be read
            # off a comparison with a constant: a scald above 84 after a rise from 40
            # carries on the falling piece, whatever the clauses' order; a floor on two
            # sides, (or (<= ?t 6) (>= ?t 20)), becomes one clause a side
            tests = c.test.args if isinstance(c.test, ast.Call) and c.test.op == "or" else (c.test,)
            meets = [_meeting(t, floor.value, [cs[j].value for j in graded]) for t in tests]
            if all(m is not None for m in meets):
                out.extend(ast.CondClause(t, m) for t, m in zip(tests, meets, strict=True))
                continue
            before = [j for j in graded if j < i]
            value = cs[before[-1] if before else graded[0]].value
        out.append(ast.CondClause(c.test, value))
    return ast.Cond(tuple(out))


def _meeting(test: ast.Expr, floor: float, pieces: list[ast.Expr]) -> ast.Expr | None:
    """Of `pieces`, the one equal to `floor` where `test`, a comparison of a variable with
    a constant, flips; None when the test is of another shape or no one piece meets it."""
    if not (isinstance(test, ast.Call) and test.op in ("<", "<=", ">", ">=") and len(test.args) == 2):
        return None
    a, b = test.args
    var, at = (a, b) if isinstance(a, ast.Var) else (b, a)
    if not (isinstance(var, ast.Var) and isinstance(at, ast.Num)):
        return None
    found = []
    for p in pieces:
        v = fold(substitute(p, {var.name: at}))
        if isinstance(v, ast.Num) and abs(v.value - floor) <= 1e-9 * max(1.0, abs(floor)):
            found.append(p)
    return found[0] if len(found) == 1 else None


def fold(e: ast.Expr) -> ast.Expr:
    """Light simplification for readable learned knowledge: fold constant arithmetic,
    drop additions of 0 and multiplications by 1."""
    match e:
        case ast.Call(op=op, args=args):
            args = tuple(fold(a) for a in args)
            if op in _ARITH and args and all(isinstance(a, ast.Num) for a in args):
                vals = [float(a.value) for a in args]
                try:
                    if op == "+":
                        v = sum(vals)
                    elif op == "*":
                        v = math.prod(vals)
                    elif op == "-":
                        v = -vals[0] if len(vals) == 1 else vals[0] - sum(vals[1:])
                    else:
                        v = vals[0]
                        for x in vals[1:]:
                            v /= x
                    return ast.Num(v)
                except ZeroDivisionError:
                    return ast.Call(op, args)
            if op == "+":
                kept = tuple(a for a in args if not (isinstance(a, ast.Num) and a.value == 0))
                if len(kept) == 1:
                    return kept[0]
                return ast.Call(op, kept) if kept else ast.Num(0.0)
            if (
                op == "-"
                and len(args) == 2
                and isinstance(args[1], ast.Call)
                and args[1].op == "-"
                and len(args[1].args) == 2
                and args[1].args[0] == args[0]
            ):
                return args[1].args[1]  # (- c (- c x)) = x, as negated targets produce
            if op == "*" and any(isinstance(a, ast.Num) and a.value == 0 for a in args):
                return ast.Num(0.0)
            if op == "*":
                kept = tuple(a for a in args if not (isinstance(a, ast.Num) and a.value == 1))
                if len(kept) == 1:
                    return kept[0]
                return ast.Call(op, kept) if kept else ast.Num(1.0)
            return ast.Call(op, args)
        case ast.Cond(clauses=cs):
            return ast.Cond(tuple(ast.CondClause(fold(c.test), fold(c.value)) for c in cs))
    return e


def unclipped(e: ast.Expr) -> ast.Expr:
    """An increment with its clips taken off, as a target's graded core is its veracity
    unclipped: clay that hardens only above 500 degrees, ``(max 0 (/ (- ?c 500) 100))``,
    reads ``(/ (- ?c 500) 100)``, so heating from cold shows progress; water fed from a
    header, ``(max 0.0 (- ?a ?l))``, stops where ``(- ?a ?l)`` does."""
    match e:
        case ast.Call(op="min" | "max" | "clamp"):
            core = graded_core(e)
            return unclipped(core) if core != e else e
        case ast.Call(op=op, args=args):
            return ast.Call(op, tuple(unclipped(a) for a in args))
    return e


def pieces(e: ast.Expr, limit: int = 64) -> list[ast.Expr]:
    """e with every ``min``/``max``/``clamp`` replaced by one of its arguments, each
    choice once: the pieces of a piecewise expression. A clamped gate,
    ``(- (min 1 (max 0 (+ ?o ?w))) ?o)``, has the piece ``(- 1 ?o)``, which says where
    it stops. [] when there are more than `limit` pieces."""
    match e:
        case ast.Call(op="min" | "max" | "clamp", args=args):
            out = [p for a in args for p in pieces(a, limit)]
        case ast.Call(op=op, args=args):
            out = [ast.Call(op, ())]
            for a in args:
                ps = pieces(a, limit)
                out = [ast.Call(op, (*c.args, p)) for c in out for p in ps]
                if not ps or len(out) > limit:
                    return []
        case _:
            # a cond is taken whole: which clause holds is a test, not a choice of value
            return [e]
    return out if len(out) <= limit else []


def terms(e: ast.Expr, functions: Mapping[str, ast.Function] | None = None) -> list[tuple[float, ast.Expr]] | None:
    """e as a sum of constant multiples of terms, [(c, term), ...]: sums and differences
    flattened, a constant factor or divisor distributed over them, a user function read
    through its body; any other expression is one term (a constant is c x 1). A
    drone's ``(- 1 (/ (+ (abs (- ?a ?x)) (abs (- ?b ?y))) 4))`` is 1 - |a - x| / 4 -
    |b - y| / 4. None for an expansion larger than MAX_TERMS."""
    out: list[tuple[float, ast.Expr]] = []

    def walk(x: ast.Expr, c: float, depth: int) -> bool:
        if len(out) > MAX_TERMS:
            return False
        match x:
            case ast.Num(value=v) if isinstance(v, int | float):
                out.append((c * float(v), ast.Num(1.0)))
                return True
            case ast.Call(op="+", args=args):
                return all(walk(a, c, depth) for a in args)
            case ast.Call(op="-", args=(a,)):
                return walk(a, -c, depth)
            case ast.Call(op="-", args=(a, *rest)):
                return walk(a, c, depth) and all(walk(b, -c, depth) for b in rest)
            case ast.Call(op="*", args=args) if sum(not isinstance(a, ast.Num) for a in args) <= 1:
                k = math.prod(float(a.value) for a in args if isinstance(a, ast.Num))
                inner = [a for a in args if not isinstance(a, ast.Num)]
                return walk(inner[0], c * k, depth) if inner else walk(ast.Num(k), c, depth)
            case ast.Call(op="/", args=(a, *rest)) if rest and all(isinstance(b, ast.Num) and b.value for b in rest):
                return walk(a, c / math.prod(float(b.value) for b in rest), depth)
            case ast.Call(op=op, args=args) if functions and op in functions and depth < _INLINE:
                fn = functions[op]
                return walk(substitute(fn.body, dict(zip(fn.params, args, strict=True))), c, depth + 1)
        out.append((c, x))
        return True

    return out if walk(e, 1.0, 0) else None


def clip01(e: ast.Expr) -> ast.Expr:
    """``(max 0.0 (min 1.0 e))``: a veracity as belief processing clips it."""
    return ast.Call("max", (ast.Num(0.0), ast.Call("min", (ast.Num(1.0), e))))


def calls(e: ast.Expr):
    """The operators of every call in e, outermost first."""
    match e:
        case ast.Call(op=op, args=args):
            yield op
            for a in args:
                yield from calls(a)
        case ast.Cond(clauses=cs):
            for c in cs:
                yield from calls(c.test)
                yield from calls(c.value)


# ---------------------------------------------------------------- polynomials

# A polynomial: monomial -> coefficient, a monomial a sorted tuple of (atom, power). An
# atom is a variable or a subexpression that is no polynomial (a call of abs, a
# quotient by a variable) and does not read the variable being solved for.
Poly = dict[tuple, float]
MAX_TERMS = 256  # an expansion larger than this is given up (it would not be linear anyway)
_INLINE = 8  # user functions calling user functions: how deep they are read through


def linear(e: ast.Expr, var: str, functions: Mapping[str, ast.Function] | None = None) -> tuple[Poly, Poly] | None:
    """(slope, intercept) of e as an exact polynomial in `var` of degree at most 1, each a
    polynomial in what else e reads (a user function read through its body, a constant
    `cond` test decided); None when e is not of that form (reads var under abs, min, a
    test or a divisor). Exact: no sampling, so ``(abs ?x)`` is not linear anywhere."""
    p = _poly(e, var, functions or {}, 0)
    if p is None:
        return None
    slope: Poly = {}
    intercept: Poly = {}
    for mono, c in p.items():
        power = dict(mono).get(var, 0)
        if power > 1:
            return None
        if power == 1:
            _add_term(slope, tuple(m for m in mono if m[0] != var), c)
        else:
            _add_term(intercept, mono, c)
    return slope, intercept


def constant(p: Poly, eps: float = 1e-12) -> float | None:
    """The polynomial's value when it is a constant (terms below eps dropped), else None."""
    terms = {m: c for m, c in p.items() if abs(c) > eps}
    if any(m != () for m in terms):
        return None
    return terms.get((), 0.0)


def ratio(p: Poly, q: Poly, eps: float = 1e-12) -> float | None:
    """The constant r with p = r x q, q not 0; else None."""
    qs = {m: c for m, c in q.items() if abs(c) > eps}
    ps = {m: c for m, c in p.items() if abs(c) > eps}
    if not qs or set(ps) - set(qs):
        return None
    m0 = next(iter(qs))
    r = ps.get(m0, 0.0) / qs[m0]
    if all(abs(ps.get(m, 0.0) - r * c) <= 1e-9 * max(1.0, abs(c), abs(r * c)) for m, c in qs.items()):
        return r
    return None


def _add_term(p: Poly, mono: tuple, c: float) -> None:
    p[mono] = p.get(mono, 0.0) + c


def _times(a: Poly, b: Poly) -> Poly | None:
    if len(a) * len(b) > MAX_TERMS:
        return None
    out: Poly = {}
    for ma, ca in a.items():
        for mb, cb in b.items():
            powers = dict(ma)
            for atom, k in mb:
                powers[atom] = powers.get(atom, 0) + k
            _add_term(out, tuple(sorted(powers.items(), key=repr)), ca * cb)
    return out


def _poly(e: ast.Expr, var: str, functions: Mapping[str, ast.Function], depth: int) -> Poly | None:
    match e:
        case ast.Num(value=v) if not isinstance(v, bool):
            return {(): float(v)}
        case ast.Var(name=n):
            return {((n, 1),): 1.0}
        case ast.Call(op="+", args=args):
            out: Poly = {}
            for a in args:
                pa = _poly(a, var, functions, depth)
                if pa is None:
                    return None
                for m, c in pa.items():
                    _add_term(out, m, c)
            return out
        case ast.Call(op="-", args=(only,)):
            p = _poly(only, var, functions, depth)
            return None if p is None else {m: -c for m, c in p.items()}
        case ast.Call(op="-", args=(first, *rest)):
            return _poly(ast.Call("+", (first, *(ast.Call("-", (r,)) for r in rest))), var, functions, depth)
        case ast.Call(op="*", args=args):
            out = {(): 1.0}
            for a in args:
                pa = _poly(a, var, functions, depth)
                if pa is None:
                    return None
                out = _times(out, pa)
                if out is None:
                    return None
            return out
        case ast.Call(op="/", args=(num, *dens)) if dens:
            p = _poly(num, var, functions, depth)
            for d in dens:
                if p is None:
                    return None
                k = fold(d)
                if isinstance(k, ast.Num) and not isinstance(k.value, bool) and k.value != 0:
                    p = {m: c / float(k.value) for m, c in p.items()}
                elif var in free_vars(d):
                    return None  # var in a divisor: not a polynomial in var
                else:
                    p = _times(p, {((ast.Call("/", (ast.Num(1.0), d)), 1),): 1.0})
            return p
        case ast.Call(op=op, args=args) if op in functions and depth < _INLINE:
            fn = functions[op]
            if len(args) != len(fn.params):
                return None
            return _poly(substitute(fn.body, dict(zip(fn.params, args, strict=True))), var, functions, depth + 1)
        case ast.Cond(clauses=cs) if var in free_vars(e):
            for c in cs:
                test = _decided(c.test)
                if test is None:
                    return None
                if test:
                    return _poly(c.value, var, functions, depth)
            return None
        case ast.Call(op="if", args=(test, then, other)) if var in free_vars(e):
            # the same as a two-clause cond: decided once a control is put in
            decided = _decided(test)
            return None if decided is None else _poly(then if decided else other, var, functions, depth)
    if var in free_vars(e):
        return None
    value = _evaluated(e)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return {(): float(value)}  # a constant call, (max 0.0 1.0)
    return {((e, 1),): 1.0}  # an atom: what var does not reach


def _decided(test: ast.Expr) -> bool | None:
    """A `cond` test's truth when it is constant (``(> 1.0 0.0)`` once a control is put
    in), else None."""
    if isinstance(test, ast.Sym) and test.name == "t":
        return True
    value = _evaluated(test)
    return None if value is None else bool(value)


def constant_value(e: ast.Expr) -> object | None:
    """The value of an expression that reads no variable (``(* 3 (max 0 1))``), or None."""
    return _evaluated(e)


def _evaluated(e: ast.Expr) -> object | None:
    """The value of an expression that reads no variable and calls only built-in
    functions and operators; None for any other (or one that faults)."""
    if free_vars(e) or any(op not in FUNCTIONS and op not in _TESTS for op in calls(e)):
        return None
    try:
        return compile_expr(e, FunctionLibrary({}))({})
    except Exception:  # noqa: BLE001 - a constant that faults decides nothing
        return None
