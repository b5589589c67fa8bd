"""Interval enclosures of pug expressions, for the learner's decisions (issue 9 case 1).

`enclosure(expr, library)` compiles an expression once into a tree of closures that,
given a box (each variable an interval), returns an interval holding the value of the
expression at *every* point of the box where it has a numeric value, with an interval
enclosure of its gradient with respect to the box's moving variables. Points where the
expression faults (a square root of a negative, a division by zero) have no value and
are left out, as the maximiser counts them (`analyse._safe`).

Values flowing through the tree are

* ``(lo, hi)`` tuples of floats for numbers (infinite ends for "unbounded");
* `Truth` for booleans (may it be false? may it be true?);
* ``str`` for symbols and strings, which are never ranges;
* ``None`` for "no value anywhere in the box" (every point faults).

Each closure returns ``(value, gradient)``; the gradient is a tuple of intervals, one per
moving variable, or None where it is unknown. It is None wherever the expression may be
discontinuous or undefined somewhere in the box (a `cond` whose chosen clause is not
decided there, `floor`, `sign` or `wrap180` across a jump, a square root or a division
whose argument leaves its domain): so a gradient, when given, is a valid Lipschitz
bound on the whole box, which is what the mean-value form and the monotonicity test of
the branch and bound (`analyse.maximise`) need.

Rounding: every arithmetic result is widened one ulp outward (IEEE operations are
correctly rounded, so this encloses the exact result); results of library functions
(exp, sin, ...) are widened by a relative 1e-15, several ulps.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable, Mapping

from pug.expr import FUNCTIONS, TRUE_SYMBOLS, FunctionLibrary
from pug.syntax import ast

INF = math.inf
WHOLE = (-INF, INF)
ZERO = (0.0, 0.0)
_PI = math.pi
_HALF_PI = math.pi / 2
_TWO_PI = 2 * math.pi
_D2R = math.pi / 180.0
_R2D = 180.0 / math.pi
_DOWN, _UP = math.nextafter, math.nextafter


class Truth:
    """A boolean over a box: whether it may be false, whether it may be true."""

    __slots__ = ("false", "true")

    def __init__(self, false: bool, true: bool) -> None:
        self.false, self.true = false, true

    def __repr__(self) -> str:
        return f"Truth(false={self.false}, true={self.true})"


TRUE, FALSE, EITHER = Truth(False, True), Truth(True, False), Truth(True, True)

Interval = tuple[float, float]
Grad = tuple[Interval, ...] | None
Node = Callable[[Mapping], tuple[object, Grad]]


# ---------------------------------------------------------------- interval arithmetic


def _out(lo: float, hi: float) -> Interval:
    """One ulp outward; a NaN or inverted end (inf - inf) gives the whole line."""
    if not lo <= hi:
        return WHOLE
    return (_DOWN(lo, -INF), _UP(hi, INF))


def _wide(lo: float, hi: float) -> Interval:
    """A relative 1e-15 outward, for library functions (a few ulps of error)."""
    if not lo <= hi:
        return WHOLE
    if -INF < lo < INF:
        lo -= abs(lo) * 1e-15 + 1e-300
    if -INF < hi < INF:
        hi += abs(hi) * 1e-15 + 1e-300
    return (lo, hi)


def _m(x: float, y: float) -> float:
    """A product of interval ends, with 0 x inf = 0 (an end at inf stands for large
    finite values, and 0 times any of them is 0)."""
    return 0.0 if x == 0.0 or y == 0.0 else x * y


def add(a: Interval, b: Interval) -> Interval:
    lo, hi = a[0] + b[0], a[1] + b[1]  # _out inlined: the hot path of every sum
    return (_DOWN(lo, -INF), _UP(hi, INF)) if lo <= hi else WHOLE


def sub(a: Interval, b: Interval) -> Interval:
    lo, hi = a[0] - b[1], a[1] - b[0]
    return (_DOWN(lo, -INF), _UP(hi, INF)) if lo <= hi else WHOLE


def neg(a: Interval) -> Interval:
    return (-a[1], -a[0])


def mul(a: Interval, b: Interval) -> Interval:
    a0, a1 = a
    b0, b1 = b
    if a0 >= 0.0 and b0 >= 0.0 and a1 < INF and b1 < INF:
        lo, hi = a0 * b0, a1 * b1  # _out inlined: the commonest product
        return (_DOWN(lo, -INF), _UP(hi, INF)) if lo <= hi else WHOLE
    if b0 == b1 and -INF < b0 < INF:  # times a number
        if b0 >= 0.0:
            return _out(_m(a0, b0), _m(a1, b0))
        return _out(_m(a1, b0), _m(a0, b0))
    if a == ZERO or b == ZERO:
        return ZERO
    # The smallest and largest of the four corner products (`_m`), picked by the ends'
    # signs instead of computing all four: rounding is monotone, so the corner that is
    # extreme in exact arithmetic is extreme among the rounded products too, and the
    # one ulp outward erases the sign of a zero (tests/test_interval.py holds this to
    # min and max of the four, bit for bit).
    if a0 >= 0.0:
        if b0 >= 0.0:
            lo, hi = _m(a0, b0), _m(a1, b1)
        elif b1 <= 0.0:
            lo, hi = _m(a1, b0), _m(a0, b1)
        else:
            lo, hi = _m(a1, b0), _m(a1, b1)
    elif a1 <= 0.0:
        if b0 >= 0.0:
            lo, hi = _m(a0, b1), _m(a1, b0)
        elif b1 <= 0.0:
            lo, hi = _m(a1, b1), _m(a0, b0)
        else:
            lo, hi = _m(a0, b1), _m(a0, b0)
    elif b0 >= 0.0:
        lo, hi = _m(a0, b1), _m(a1, b1)
    elif b1 <= 0.0:
        lo, hi = _m(a1, b0), _m(a0, b0)
    else:
        lo, hi = min(_m(a0, b1), _m(a1, b0)), max(_m(a0, b0), _m(a1, b1))
    return (_DOWN(lo, -INF), _UP(hi, INF)) if lo <= hi else WHOLE


def div(a: Interval, b: Interval) -> Interval | None:
    """a / b; None when b is exactly 0 (every point faults), the whole line when b
    contains 0."""
    if b[0] == 0.0 == b[1]:
        return None
    if b[0] <= 0.0 <= b[1]:
        return WHOLE
    a0, a1 = a
    b0, b1 = b
    if -INF < a0 and a1 < INF and -INF < b0 and b1 < INF:
        # finite ends, a divisor without 0: four quotients, none NaN (the common case)
        p, q, r, s = a0 / b0, a0 / b1, a1 / b0, a1 / b1
        return _out(min(p, q, r, s), max(p, q, r, s))
    q = [x / y for x in a for y in b if not (math.isinf(x) and math.isinf(y))]
    if len(q) < 4 or any(v != v for v in q):
        return WHOLE
    return _out(min(q), max(q))


def scale(a: Interval, k: float) -> Interval:
    return mul(a, (k, k))


def hull(a: Interval, b: Interval) -> Interval:
    return (min(a[0], b[0]), max(a[1], b[1]))


def _ghull(ga: Grad, gb: Grad) -> Grad:
    if ga is None or gb is None:
        return None
    return tuple(map(hull, ga, gb))


# ---------------------------------------------------------------- value kinds


def number(v: object) -> Interval | None:
    """A value as a number interval (booleans as 0/1, as Python computes); None for a
    symbol, whose arithmetic faults or gives no number."""
    if isinstance(v, tuple):
        return v
    if isinstance(v, Truth):
        return (0.0 if v.false else 1.0, 1.0 if v.true else 0.0)
    return None


def truth(v: object) -> Truth | None:
    """Python truthiness of a value over the box."""
    if isinstance(v, Truth):
        return v
    if isinstance(v, tuple):
        may_false = v[0] <= 0.0 <= v[1]
        may_true = not (v[0] == 0.0 == v[1])
        return Truth(may_false, may_true)
    if isinstance(v, str):
        return TRUE if v else FALSE
    return None


def point(v: object) -> object:
    """A state value (a number, a bool, a symbol) as a value of this module."""
    if isinstance(v, bool):
        return TRUE if v else FALSE
    if isinstance(v, (int, float)):
        return (float(v), float(v))
    return v


# ---------------------------------------------------------------- the compiler

_FUNCTIONS_OF: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def reference_enclosure(expr: ast.Expr, library: FunctionLibrary) -> Node:
    """The closure tree of expr: call it with a mapping variable -> (value, gradient).
    It states the enclosures plainly; `enclosure` (generated code, below) is what the
    learner runs, and a property test holds the two equal."""
    return _Compiler(library).node(expr)


class _Compiler:
    def __init__(self, library: FunctionLibrary) -> None:
        self.library = library
        functions = _FUNCTIONS_OF.get(library)
        if functions is None:
            functions = _FUNCTIONS_OF[library] = {}
        self.functions: dict[str, Node] = functions  # user function name -> its body's tree

    def node(self, e: ast.Expr) -> Node:
        match e:
            case ast.Num(value=v):
                const = (float(v), float(v))
                return lambda env: (const, ())
            case ast.Var(name=n):
                return lambda env: env.get(n, (None, None))
            case ast.Sym(name=n):
                if n.startswith("$"):
                    return lambda env: env.get(n, (None, None))
                value = TRUE if n in TRUE_SYMBOLS else n
                return lambda env: (value, ())
            case ast.Str(value=v):
                return lambda env: (v, ())
            case ast.Cond(clauses=cs):
                return _cond([(self.node(c.test), self.node(c.value), _bound_of(c.test)) for c in cs])
            case ast.Call(op="if", args=(test, then, other)):
                always = (lambda env: (TRUE, ()), self.node(other), None)
                return _cond([(self.node(test), self.node(then), _bound_of(test)), always])
            case ast.Call(op=op, args=args):
                return self.call(op, [self.node(a) for a in args])
        raise TypeError(f"not an expression: {e!r}")

    def call(self, op: str, args: list[Node]) -> Node:
        if op in _LOGIC:
            return _LOGIC[op](args)
        if op in _COMPARE:
            return _compare(op, args)
        if op in _ARITH or op in _UNARY or op in _NARY:
            return _numeric(op, args)
        if op in self.library.forms:
            return self.user(op, args)
        raise TypeError(f"unknown operator '{op}'")

    def user(self, name: str, args: list[Node]) -> Node:
        """A user `function`: its body compiled once per library, called with the
        arguments' (value, gradient) pairs as its parameters, so the chain rule runs
        through it."""
        form = self.library.forms[name]
        functions = self.functions
        if name not in functions:
            functions[name] = lambda env: (None, None)  # a cycle the checker refuses
            functions[name] = self.node(form.body)
        params = form.params

        def f(env):
            return functions[name](dict(zip(params, (a(env) for a in args), strict=True)))

        return f


# ---------------------------------------------------------------- choice and logic


def _cond(clauses: list[tuple[Node, Node, tuple | None]]) -> Node:
    """The hull of the values of the clauses that may be chosen somewhere in the box.

    A test comparing a variable with a number narrows that variable: inside its
    clause to where the test holds, in the later clauses to where it fails (a clipped
    veracity's graded clause is then judged only between its clips). The gradient is
    the chosen clause's when one clause is chosen on the whole box; when a test on a
    variable is undecided, the hull of both sides' gradients, provided both sides take
    the same value where the variable crosses the test's number (they join, as a
    clipped veracity's do); else unknown. A symbol's value is followed only when its
    clause is chosen on the whole box."""

    def value_from(i: int, env: Mapping) -> tuple[object, Grad]:
        if i == len(clauses):
            return _NOTHING  # no clause applies: a fault
        test, value, cut = clauses[i]
        t = truth(test(env)[0])
        if t is None:
            return _NOTHING  # the test faults: the points reaching it have no value
        if not t.false:
            return value(env)
        if not t.true:
            return value_from(i + 1, env)
        inside, rest = _narrow(env, cut, t)
        here = value(inside) if inside is not None else _NOTHING
        later = value_from(i + 1, rest) if rest is not None else _NOTHING
        a, b = number(here[0]), number(later[0])
        if a is None or b is None:
            return (a if b is None else b), None
        grad = None
        ga, gb = _kind_grad(*here), _kind_grad(*later)
        if cut is not None and ga is not None and gb is not None and _joins(i, env, cut):
            grad = _ghull(_full(ga, gb), _full(gb, ga))
        return hull(a, b), grad

    def _joins(i: int, env: Mapping, cut: tuple) -> bool:
        """Clause i and the clauses after it take one value where the variable crosses."""
        name, c, _ = cut
        at = {**env, name: ((c, c), env[name][1])}
        a, b = number(clauses[i][1](at)[0]), number(value_from(i + 1, at)[0])
        if a is None or b is None:
            return False
        tol = JOIN * (1.0 + abs(a[0]))
        return max(a[1], b[1]) - min(a[0], b[0]) <= tol

    def f(env):
        return value_from(0, env)

    return f


JOIN = 1e-12  # two sides of a test join when their values at its number are this close


def _bound_of(test: ast.Expr) -> tuple[str, float, bool] | None:
    """(variable, number, True when the test holds below it) for a test such as
    ``(<= ?w 0)`` or ``(> 10 ?w)``; None for any other test."""
    match test:
        case ast.Call(op="<" | "<=" | ">" | ">=" as op, args=(ast.Var(name=n), ast.Num(value=c))):
            return (n, float(c), op in ("<", "<="))
        case ast.Call(op="<" | "<=" | ">" | ">=" as op, args=(ast.Num(value=c), ast.Var(name=n))):
            return (n, float(c), op in (">", ">="))
    return None


def _narrow(env: Mapping, cut: tuple | None, t: Truth) -> tuple[Mapping | None, Mapping | None]:
    """The environments where the test holds and where it fails (closed ends: a
    superset of both, so still an enclosure); None where one cannot happen."""
    inside = env if t.true else None
    rest = env if t.false else None
    if cut is None or not (t.true and t.false):
        return inside, rest
    name, c, below = cut
    value, grad = env.get(name, (None, None))
    if not isinstance(value, tuple):
        return inside, rest
    lo, hi = value
    low, high = (lo, min(hi, c)), (max(lo, c), hi)
    yes, no = (low, high) if below else (high, low)
    return (
        {**env, name: (yes, grad)} if yes[0] <= yes[1] else None,
        {**env, name: (no, grad)} if no[0] <= no[1] else None,
    )


def _kind_grad(v: object, g: Grad) -> Grad:
    """The gradient of a value used as a number: a decided boolean is a constant."""
    if isinstance(v, Truth):
        return None if v is EITHER or (v.false and v.true) else ()
    return g


def _and(args: list[Node]) -> Node:
    return _logic(args, _combine_and)


def _or(args: list[Node]) -> Node:
    return _logic(args, _combine_or)


def _logic(args: list[Node], combine) -> Node:
    """and/or of booleans; over numbers (Python returns one of the operands) the hull
    of the operands."""

    def f(env):
        return _logic_of([a(env)[0] for a in args], combine)

    return f


def _logic_of(values: list, combine) -> tuple[object, Grad]:
    """`_logic` over the arguments' values (shared with the generated code)."""
    if all(isinstance(v, Truth) for v in values):
        return (combine(values) if values else combine([TRUE])), None
    nums = [number(v) for v in values]
    if any(n is None for n in nums):
        return None, None
    out = nums[0]
    for n in nums[1:]:
        out = hull(out, n)
    return out, None


def _combine_and(ts: list[Truth]) -> Truth:
    return Truth(any(t.false for t in ts), all(t.true for t in ts))


def _combine_or(ts: list[Truth]) -> Truth:
    return Truth(all(t.false for t in ts), any(t.true for t in ts))


def _not(args: list[Node]) -> Node:
    (a,) = args

    def f(env):
        return _not_of(a(env)[0])

    return f


def _not_of(v: object) -> tuple[object, Grad]:
    t = truth(v)
    return (None if t is None else Truth(t.true, t.false)), None


_LOGIC = {"and": _and, "or": _or, "not": _not}


def _lt(a: Interval, b: Interval) -> Truth:
    return Truth(a[1] >= b[0], a[0] < b[1])


def _le(a: Interval, b: Interval) -> Truth:
    return Truth(a[1] > b[0], a[0] <= b[1])


def _eq(a: Interval, b: Interval) -> Truth:
    overlap = a[0] <= b[1] and b[0] <= a[1]
    return Truth(not (a[0] == a[1] == b[0] == b[1]), overlap)


def _flip(t: Truth) -> Truth:
    return Truth(t.true, t.false)


_COMPARE = {
    "<": lambda a, b: _lt(a, b),
    "<=": lambda a, b: _le(a, b),
    ">": lambda a, b: _lt(b, a),
    ">=": lambda a, b: _le(b, a),
    "=": _eq,
    "/=": lambda a, b: _flip(_eq(a, b)),
}
_STR_COMPARE = {
    "<": lambda a, b: a < b,
    "<=": lambda a, b: a <= b,
    ">": lambda a, b: a > b,
    ">=": lambda a, b: a >= b,
    "=": lambda a, b: a == b,
    "/=": lambda a, b: a != b,
}


def _compare(op: str, args: list[Node]) -> Node:
    a, b = args
    test = _COMPARE[op]

    def f(env):
        return _compare_of(op, test, a(env)[0], b(env)[0])

    return f


def _compare_of(op: str, test, x: object, y: object) -> tuple[object, Grad]:
    """`_compare` over the arguments' values (shared with the generated code)."""
    if x is None or y is None:
        return None, None
    if isinstance(x, str) or isinstance(y, str):
        if isinstance(x, str) and isinstance(y, str):
            return (TRUE if _STR_COMPARE[op](x, y) else FALSE), None
        # a symbol and a number: never equal; an ordered comparison faults
        return ({"=": FALSE, "/=": TRUE}.get(op)), None
    x, y = number(x), number(y)
    if x is None or y is None:
        return None, None
    return test(x, y), None


# ---------------------------------------------------------------- numeric operators


def _numeric(op: str, args: list[Node]) -> Node:
    """An arithmetic operator or library function over the arguments' values (the
    common arities unrolled: this closure is most of the evaluation time)."""
    fn = _ARITH.get(op) or _NARY.get(op)
    if fn is None:
        unary = _UNARY[op]
        (a,) = args

        def one(env):
            x = a(env)
            return unary(*x) if type(x[0]) is tuple else _unary_slow(unary, x)

        return one
    if len(args) == 2:
        a, b = args
        pair = _pair_of(op, fn)

        def two(env):
            return _two_slow(pair, a(env), b(env))

        return two

    def many(env):
        return _many(fn, tuple(a(env) for a in args))

    return many


def _pair_of(op: str, fn) -> Callable:
    """The two-argument form of an operator: the loop over arguments unrolled where
    `_PAIRS` has it (the same operations), else fn over the pair."""
    pair = _PAIRS.get(op)
    if pair is None:

        def pair(x, y):
            return fn((x, y))

    return pair


_NOTHING = (None, None)


def _as_number(x: tuple[object, Grad]) -> tuple[Interval, Grad] | None:
    n = number(x[0])
    return None if n is None else (n, _kind_grad(*x))


def _plus(vals):
    if not vals:
        return ZERO, ()
    out, grad = vals[0]
    for v, g in vals[1:]:
        out = add(out, v)
        grad = _gsum(grad, g)
    return out, grad


def _gsum(ga: Grad, gb: Grad) -> Grad:
    """Gradients where () is the gradient of a constant (zero, any length)."""
    if ga is None or gb is None:
        return None
    if not ga:
        return gb
    if not gb:
        return ga
    return tuple(map(add, ga, gb))


def _gmul(g: Grad, k: Interval) -> Grad:
    if not g:
        return g
    if k[0] == k[1]:  # a constant factor, the common case: one product per end
        c = k[0]
        if c == 0.0 and -INF < k[0]:
            return (ZERO,) * len(g)
        out = []
        for lo, hi in g:  # _out(_m(.., c), _m(.., c)) inlined (c is not 0 here)
            a = 0.0 if lo == 0.0 else lo * c
            b = 0.0 if hi == 0.0 else hi * c
            if c < 0.0:
                a, b = b, a
            out.append((_DOWN(a, -INF), _UP(b, INF)) if a <= b else WHOLE)
        return tuple(out)
    return tuple([mul(x, k) for x in g])


def _gneg(g: Grad) -> Grad:
    return g if not g else tuple([(-hi, -lo) for lo, hi in g])


def _minus(vals):
    if len(vals) == 1:
        ((v, g),) = vals
        return neg(v), _gneg(g)
    out, grad = vals[0]
    for v, g in vals[1:]:
        out = sub(out, v)
        grad = _gsum(grad, _gneg(g))
    return out, grad


def _times(vals):
    if not vals:
        return (1.0, 1.0), ()
    out, grad = vals[0]
    for v, g in vals[1:]:
        grad = _gsum(_gmul(grad, v), _gmul(g, out))
        out = mul(out, v)
    return out, grad


def _divide(vals):
    if len(vals) == 1:
        vals = [((1.0, 1.0), ()), *vals]
    out, grad = vals[0]
    for v, g in vals[1:]:
        q = div(out, v)
        if q is None:
            return None, None
        if v[0] <= 0.0 <= v[1]:
            grad = None
        else:  # (a/b)' = (a' - q b') / b
            inv = div((1.0, 1.0), v)
            grad = _gmul(_gsum(grad, _gmul(g, neg(q))), inv)
        out = q
    return out, grad


_ARITH = {"+": _plus, "-": _minus, "*": _times, "/": _divide}


# the same with two arguments, unrolled: most calls have two, and this is the hot path


def _plus2(x, y):
    return add(x[0], y[0]), _gsum(x[1], y[1])


def _minus2(x, y):
    return sub(x[0], y[0]), _gsum(x[1], _gneg(y[1]))


def _times2(x, y):
    (a, ga), (b, gb) = x, y
    return mul(a, b), _gsum(_gmul(ga, b), _gmul(gb, a))


_PAIRS = {"+": _plus2, "-": _minus2, "*": _times2}


def _extreme(vals, is_max: bool):
    """min/max: the hull of the arguments that may be the extreme; min and max are
    continuous, so the hull of their gradients bounds the result's."""
    if is_max:
        floor_ = max(v[0] for v, _ in vals)
        live = [(v, g) for v, g in vals if v[1] >= floor_]
        out = (floor_, max(v[1] for v, _ in live))
    else:
        ceil_ = min(v[1] for v, _ in vals)
        live = [(v, g) for v, g in vals if v[0] <= ceil_]
        out = (min(v[0] for v, _ in live), ceil_)
    grad = live[0][1]
    for _, g in live[1:]:
        grad = _ghull(_full(grad, g), _full(g, grad))
    return out, grad


def _full(g: Grad, like: Grad) -> Grad:
    """A constant's () gradient spelled out as zeros, to take a hull with another."""
    if g == () and like:
        return (ZERO,) * len(like)
    return g


def _clamp(vals):
    """Python's clamp: lo if x < lo, else hi if x > hi, else x."""
    (x, gx), (lo, glo), (hi, ghi) = vals
    parts = []
    if x[0] < lo[1]:
        parts.append((lo, glo))
    if x[1] > hi[0] and x[1] >= lo[0]:
        parts.append((hi, ghi))
    inner = (max(x[0], lo[0]), min(x[1], hi[1]))
    if inner[0] <= inner[1]:
        parts.append((inner, gx))
    if not parts:
        return None, None
    out, grad = parts[0]
    for v, g in parts[1:]:
        out = hull(out, v)
        grad = _ghull(_full(grad, g), _full(g, grad))
    if lo[1] > hi[0]:
        grad = None  # lo may exceed hi: a jump
    return out, grad


def _expt(vals):
    """math.pow; its gradient for a constant exponent (n a^(n-1) a') or a positive
    base (a^b (b' ln a + b a'/a))."""
    (a, ga), (b, gb) = vals
    out = _pow(a, b)
    if out is None or out == WHOLE:
        return out, None
    if gb == () and b[0] == b[1]:
        if a[0] < 0.0 and b[0] != int(b[0]):
            return out, None
        lower = _pow(a, (b[0] - 1.0, b[0] - 1.0))
        if lower is None or lower == WHOLE:
            return out, (() if ga == () else None)
        return out, _gmul(ga, mul(b, lower))
    if a[0] > 0.0:
        ratio = div(b, a) or WHOLE
        return out, _gmul(_gsum(_gmul(gb, _log(a)), _gmul(ga, ratio)), out)
    return out, None


def _pow(a: Interval, b: Interval) -> Interval | None:
    """math.pow over intervals: exactly for a point integer exponent; for another
    exponent on the base's part >= 0 (a negative base faults), by the corners, as a^b
    is monotone in each argument there. None when every point faults."""
    n = b[0]
    if b[0] == b[1] and n == int(n) and abs(n) < 1e15:
        n = int(n)
        if n == 0:
            return (1.0, 1.0)
        if n < 0 and a[0] <= 0.0 <= a[1]:
            return None if a == ZERO else WHOLE
        try:
            ends = (math.pow(a[0], n), math.pow(a[1], n))
        except (OverflowError, ValueError):
            return WHOLE
        if n % 2 == 0 and n > 0 and a[0] <= 0.0 <= a[1]:
            return _wide(0.0, max(ends))
        return _wide(min(ends), max(ends))
    if a[0] < 0.0:
        if b[0] < b[1]:
            return WHOLE  # integers inside b allow a negative base
        if a[1] < 0.0:
            return None
        a = (0.0, a[1])
    corners = []
    for x in a:
        for y in b:
            try:
                corners.append(INF if x == 0.0 and y < 0.0 else math.pow(x, y))
            except (OverflowError, ValueError):
                return WHOLE
    return _wide(min(corners), max(corners))


_NARY = {
    "min": lambda vals: _extreme(vals, False),
    "max": lambda vals: _extreme(vals, True),
    "clamp": _clamp,
    "expt": _expt,
    "atan2": lambda vals: _atan2(vals, 1.0),
    "atan2d": lambda vals: _atan2(vals, _R2D),
}


# one-argument functions: (value, gradient) -> (value, gradient)


def _monotone(fn, deriv=None, lo_dom=-INF, hi_dom=INF, rng=WHOLE, increasing=True, open_lo=False):
    """A continuous monotone function on [lo_dom, hi_dom] (open at lo_dom if open_lo):
    its value at the ends, clipped to rng; the gradient needs the argument inside the
    domain (and its derivative, `deriv`, over the argument)."""

    def f(v: Interval, g: Grad):
        lo, hi = max(v[0], lo_dom), min(v[1], hi_dom)
        if lo > hi or (open_lo and hi <= lo_dom):
            return None, None
        inside = v[0] >= lo_dom and v[1] <= hi_dom and not (open_lo and v[0] <= lo_dom)
        a = _call(fn, lo, -INF if increasing else INF)
        b = _call(fn, hi, INF if increasing else -INF)
        out = _wide(a, b) if increasing else _wide(b, a)
        out = (max(out[0], rng[0]), min(out[1], rng[1]))
        if g == ():
            return out, ()  # a constant argument
        if g is None or not inside or deriv is None:
            return out, None
        return out, _gmul(g, deriv(v))

    return f


def _call(fn, x: float, overflow: float) -> float:
    if x in (-INF, INF):
        try:
            return fn(x)
        except (OverflowError, ValueError):
            return overflow
    try:
        return fn(x)
    except OverflowError:
        return overflow
    except ValueError:  # log(0): the open end of a domain
        return -INF


def _exp_d(v):
    return _wide(_call(math.exp, v[0], INF), _call(math.exp, v[1], INF))


def _log(v: Interval) -> Interval:
    return _wide(_call(math.log, v[0], -INF) if v[0] > 0 else -INF, _call(math.log, v[1], INF))


def _sqrt_d(v):
    r = _wide(math.sqrt(max(v[0], 0.0)), math.sqrt(v[1]) if v[1] < INF else INF)
    return div((0.5, 0.5), r) or WHOLE


def _asin_d(v):
    inner = sub((1.0, 1.0), mul(v, v))
    inner = (max(inner[0], 0.0), inner[1])
    return div((1.0, 1.0), _wide(math.sqrt(inner[0]), math.sqrt(inner[1]))) or WHOLE


def _atan_d(v):
    return div((1.0, 1.0), add((1.0, 1.0), _sq(v))) or WHOLE


def _sq(v: Interval) -> Interval:
    if v[0] <= 0.0 <= v[1]:
        return _out(0.0, max(_m(v[0], v[0]), _m(v[1], v[1])))
    return mul(v, v)


def _trig(v: Interval, phase: float) -> Interval:
    """sin(x + phase) over an interval: its ends, and +-1 where a peak lies inside."""
    lo, hi = v[0] + phase, v[1] + phase
    if not (-INF < lo and hi < INF) or hi - lo >= _TWO_PI:
        return (-1.0, 1.0)
    ends = (math.sin(lo), math.sin(hi))
    out_lo, out_hi = min(ends), max(ends)
    k = math.ceil((lo - _HALF_PI) / _TWO_PI)  # a peak at pi/2 + 2 k pi
    if _HALF_PI + k * _TWO_PI <= hi + 1e-12:
        out_hi = 1.0
    k = math.ceil((lo + _HALF_PI) / _TWO_PI)  # a trough at -pi/2 + 2 k pi
    if -_HALF_PI + k * _TWO_PI <= hi + 1e-12:
        out_lo = -1.0
    lo_, hi_ = _wide(out_lo, out_hi)
    return (max(lo_, -1.0), min(hi_, 1.0))


def _sin(v, g, factor=1.0):
    x = scale(v, factor) if factor != 1.0 else v
    out = _trig(x, 0.0)
    return out, _gmul(g, scale(_trig(x, _HALF_PI), factor))


def _cos(v, g, factor=1.0):
    x = scale(v, factor) if factor != 1.0 else v
    out = _trig(x, _HALF_PI)
    return out, _gmul(g, scale(neg(_trig(x, 0.0)), factor))


def _tan(v, g, factor=1.0):
    x = scale(v, factor) if factor != 1.0 else v
    if not (-INF < x[0] and x[1] < INF):
        return WHOLE, None
    k = math.ceil((x[0] - _HALF_PI) / _PI)  # a pole at pi/2 + k pi
    if _HALF_PI + k * _PI <= x[1] + 1e-12:
        return WHOLE, None
    out = _wide(math.tan(x[0]), math.tan(x[1]))
    return out, _gmul(g, scale(add((1.0, 1.0), _sq(out)), factor))


def _inverse(fn, deriv, lo_dom, hi_dom, rng, increasing, factor):
    base = _monotone(fn, deriv, lo_dom, hi_dom, rng, increasing)

    def f(v, g):
        out, grad = base(v, g)
        if out is None or factor == 1.0:
            return out, grad
        return scale(out, factor), _gmul(grad, (factor, factor))

    return f


def _wrap180(v, g):
    lo, hi = v
    if not (-INF < lo and hi < INF) or hi - lo >= 360.0:
        return (-180.0, 180.0), None
    w = FUNCTIONS["wrap180"][2](lo)
    slack = (abs(lo) + abs(hi) + 360.0) * 1e-15
    if w + (hi - lo) + slack < 180.0 and w - slack > -180.0:
        return (w - slack, w + (hi - lo) + slack), g
    return (-180.0, 180.0), None


def _sign(v, g):
    lo, hi = (1.0 if v[0] > 0 else (-1.0 if v[0] < 0 else 0.0)), (1.0 if v[1] > 0 else (-1.0 if v[1] < 0 else 0.0))
    return (lo, hi), (_zero_like(g) if lo == hi else None)


def _floor(v, g):
    lo = math.floor(v[0]) if v[0] > -INF else -INF
    hi = math.floor(v[1]) if v[1] < INF else INF
    return (float(lo), float(hi)), (_zero_like(g) if lo == hi else None)


def _zero_like(g: Grad) -> Grad:
    return () if not g else (ZERO,) * len(g)


def _abs(v, g):
    lo, hi = v
    if lo >= 0.0:
        return v, g
    if hi <= 0.0:
        return neg(v), _gneg(g)
    out = (0.0, max(-lo, hi))
    return out, (None if g is None else tuple(hull(x, neg(x)) for x in g))


def _atan2(vals, factor: float):
    """atan2 over a box: from its corners, unless the box holds the origin or meets the
    branch cut (y = 0, x < 0), where it is anything in [-pi, pi]."""
    (y, gy), (x, gx) = vals
    full = (-_PI * factor, _PI * factor)
    if (y[0] <= 0.0 <= y[1] and x[0] < 0.0) or not all(-INF < e < INF for e in (*x, *y)):
        return _wide(*full), None
    corners = [math.atan2(b, a) for b in y for a in x]
    out = _wide(min(corners) * factor, max(corners) * factor)
    # d atan2(y, x) = (x dy - y dx) / (x^2 + y^2)
    r2 = add(_sq(x), _sq(y))
    inv = div((factor, factor), r2)
    if inv is None or inv == WHOLE:
        return out, None
    grad = _gsum(_gmul(gy, x), _gmul(gx, neg(y)))
    return out, _gmul(grad, inv)


_UNARY: dict[str, Callable] = {
    "abs": _abs,
    "sqrt": _monotone(math.sqrt, _sqrt_d, lo_dom=0.0),
    "exp": _monotone(math.exp, _exp_d),
    "log": _monotone(math.log, lambda v: div((1.0, 1.0), v) or WHOLE, lo_dom=0.0, open_lo=True),
    "sin": _sin,
    "cos": _cos,
    "tan": _tan,
    "asin": _inverse(math.asin, _asin_d, -1.0, 1.0, (-_HALF_PI, _HALF_PI), True, 1.0),
    "acos": _inverse(math.acos, lambda v: neg(_asin_d(v)), -1.0, 1.0, (0.0, _PI), False, 1.0),
    "atan": _inverse(math.atan, _atan_d, -INF, INF, (-_HALF_PI, _HALF_PI), True, 1.0),
    "sind": lambda v, g: _sin(v, g, _D2R),
    "cosd": lambda v, g: _cos(v, g, _D2R),
    "tand": lambda v, g: _tan(v, g, _D2R),
    "asind": _inverse(math.asin, _asin_d, -1.0, 1.0, (-_HALF_PI, _HALF_PI), True, _R2D),
    "acosd": _inverse(math.acos, lambda v: neg(_asin_d(v)), -1.0, 1.0, (0.0, _PI), False, _R2D),
    "atand": _inverse(math.atan, _atan_d, -INF, INF, (-_HALF_PI, _HALF_PI), True, _R2D),
    "radians": lambda v, g: (scale(v, _D2R), _gmul(g, (_D2R, _D2R))),
    "degrees": lambda v, g: (scale(v, _R2D), _gmul(g, (_R2D, _R2D))),
    "wrap180": _wrap180,
    "sign": _sign,
    "floor": _floor,
}


# ---------------------------------------------------------------- generated code


def enclosure(expr: ast.Expr, library: FunctionLibrary) -> Node:
    """The enclosure of expr as generated straight-line Python: called like the closure
    tree (`reference_enclosure`) and returning the same (value, gradient), bit for bit.

    Each *region* — the expression, each `cond` clause's test and value, each user
    function's body — is one generated function of the environment: every node is a
    local computed by the same interval operations as the tree's closure, in the same
    order, so the closures' calls, argument tuples and environment look-ups go. A
    variable is read once and a sub-expression met again in a region is read from its
    local (expressions are pure, and a region evaluates all of its nodes, as the tree
    does). A `cond` stays the tree's `_cond` over its clauses' generated regions, since
    it narrows the environment per clause; a user function's body is generated once
    per library, and a region's code object is kept by its source text."""
    return _Generator(library).region(expr)


_GENERATED_OF: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # library -> {name: Node}
_CODE: dict[str, object] = {}  # source text -> code object
CODE_KEPT = 1024


def _no_value(env: Mapping) -> tuple[object, Grad]:
    return _NOTHING  # a user function calling itself, which the checker refuses


def _always(env: Mapping) -> tuple[object, Grad]:
    return (TRUE, ())


def _unary_slow(fn, x):
    x = _as_number(x)
    return _NOTHING if x is None else fn(*x)


def _two_slow(pair, x, y):
    """pair over two arguments' values used as numbers (shared by the tree)."""
    if type(x[0]) is not tuple:
        x = _as_number(x)
        if x is None:
            return _NOTHING
    if type(y[0]) is not tuple:
        y = _as_number(y)
        if y is None:
            return _NOTHING
    return pair(x, y)


def _many(fn, args: tuple):
    vals = []
    for x in args:
        if type(x[0]) is not tuple:
            x = _as_number(x)
            if x is None:
                return _NOTHING
        vals.append(x)
    return fn(vals)


_RUNTIME = {
    "_NOTHING": _NOTHING,
    "_TRUE": TRUE,
    "_unary_slow": _unary_slow,
    "_two_slow": _two_slow,
    "_many": _many,
    "_logic_of": _logic_of,
    "_not_of": _not_of,
    "_compare_of": _compare_of,
    "_combine_and": _combine_and,
    "_combine_or": _combine_or,
}


class _Generator:
    def __init__(self, library: FunctionLibrary) -> None:
        self.library = library
        functions = _GENERATED_OF.get(library)
        if functions is None:
            functions = _GENERATED_OF[library] = {}
        self.functions: dict[str, Node] = functions  # user function name -> its body's region

    def region(self, e: ast.Expr) -> Node:
        r = _Region(self)
        out = r.emit(e)
        src = "def _enc(env):\n" + "".join(f"    {line}\n" for line in r.lines) + f"    return {out}\n"
        code = _CODE.get(src)
        if code is None:
            if len(_CODE) >= CODE_KEPT:
                _CODE.pop(next(iter(_CODE)))
            code = _CODE[src] = compile(src, "<pug:enclosure>", "exec")
        namespace = {**_RUNTIME, "_F": self.functions, **r.names}
        exec(code, namespace)
        return namespace["_enc"]

    def user(self, name: str) -> None:
        if name not in self.functions:
            self.functions[name] = _no_value
            self.functions[name] = self.region(self.library.forms[name].body)


class _Region:
    """The lines of one generated function; `emit` returns the local (or literal)
    holding a node's (value, gradient)."""

    def __init__(self, gen: _Generator) -> None:
        self.gen = gen
        self.lines: list[str] = []
        self.names: dict[str, object] = {}
        self.memo: dict[str, str] = {}

    def temp(self, code: str) -> str:
        t = f"_t{len(self.lines)}"
        self.lines.append(f"{t} = {code}")
        return t

    def name(self, value: object) -> str:
        n = f"_n{len(self.names)}"
        self.names[n] = value
        return n

    def literal(self, v: object) -> str:
        if isinstance(v, float) and not math.isfinite(v):
            return self.name(v)
        return repr(v)

    def emit(self, e: ast.Expr) -> str:
        key = repr(e)  # not e: 0.0 == -0.0, and the two give different results
        out = self.memo.get(key)
        if out is None:
            out = self.memo[key] = self._emit(e)
        return out

    def _emit(self, e: ast.Expr) -> str:
        match e:
            case ast.Num(value=v):
                c = self.literal(float(v))
                return f"(({c}, {c}), ())"
            case ast.Var(name=n):
                return self.temp(f"env.get({n!r}, _NOTHING)")
            case ast.Sym(name=n):
                if n.startswith("$"):
                    return self.temp(f"env.get({n!r}, _NOTHING)")
                return "(_TRUE, ())" if n in TRUE_SYMBOLS else f"({n!r}, ())"
            case ast.Str(value=v):
                return f"({v!r}, ())"
            case ast.Cond(clauses=cs):
                g = self.gen
                node = _cond([(g.region(c.test), g.region(c.value), _bound_of(c.test)) for c in cs])
                return self.temp(f"{self.name(node)}(env)")
            case ast.Call(op="if", args=(test, then, other)):
                g = self.gen
                node = _cond([(g.region(test), g.region(then), _bound_of(test)), (_always, g.region(other), None)])
                return self.temp(f"{self.name(node)}(env)")
            case ast.Call(op=op, args=args):
                return self.call(op, [self.emit(a) for a in args])
        raise TypeError(f"not an expression: {e!r}")

    def call(self, op: str, xs: list[str]) -> str:
        if op in ("and", "or"):
            values = ", ".join(f"{x}[0]" for x in xs)
            return self.temp(f"_logic_of([{values}], _combine_{op})")
        if op == "not":
            (x,) = xs
            return self.temp(f"_not_of({x}[0])")
        if op in _COMPARE:
            x, y = xs
            return self.temp(f"_compare_of({op!r}, {self.name(_COMPARE[op])}, {x}[0], {y}[0])")
        if op in _ARITH or op in _UNARY or op in _NARY:
            fn = _ARITH.get(op) or _NARY.get(op)
            if fn is None:
                (x,) = xs
                u = self.name(_UNARY[op])
                return self.temp(f"{u}(*{x}) if type({x}[0]) is tuple else _unary_slow({u}, {x})")
            if len(xs) == 2:
                x, y = xs
                p = self.name(_pair_of(op, fn))
                return self.temp(
                    f"{p}({x}, {y}) if type({x}[0]) is tuple and type({y}[0]) is tuple else _two_slow({p}, {x}, {y})"
                )
            return self.temp(f"_many({self.name(fn)}, ({''.join(x + ', ' for x in xs)}))")
        if op in self.gen.library.forms:
            self.gen.user(op)
            params = self.gen.library.forms[op].params
            if len(params) != len(xs):
                raise ValueError(f"'{op}' takes {len(params)} arguments, not {len(xs)}")
            pairs = ", ".join(f"{p!r}: {x}" for p, x in zip(params, xs, strict=True))
            return self.temp(f"_F[{op!r}]({{{pairs}}})")
        raise TypeError(f"unknown operator '{op}'")


def functions_read(expr: ast.Expr, library: FunctionLibrary) -> tuple[tuple[str, ast.Function], ...]:
    """The user functions an evaluation may call, with their forms, by name."""
    seen: dict[str, ast.Function] = {}

    def walk(e: ast.Expr) -> None:
        match e:
            case ast.Cond(clauses=cs):
                for c in cs:
                    walk(c.test)
                    walk(c.value)
            case ast.Call(op=op, args=args):
                if op in library.forms and op not in seen:
                    seen[op] = library.forms[op]
                    walk(library.forms[op].body)
                for a in args:
                    walk(a)

    walk(expr)
    return tuple(sorted(seen.items()))


def size(expr: ast.Expr, library: FunctionLibrary) -> int:
    """How many nodes one evaluation runs, user functions' bodies counted at each call
    (the branch and bound's budget is in these units, so a costly expression gets
    fewer boxes)."""
    memo: dict[str, int] = {}

    def count(e: ast.Expr, stack: tuple[str, ...]) -> int:
        match e:
            case ast.Cond(clauses=cs):
                return 1 + sum(count(c.test, stack) + count(c.value, stack) for c in cs)
            case ast.Call(op=op, args=args):
                own = 1 + sum(count(a, stack) for a in args)
                if op in library.forms and op not in stack:
                    if op not in memo:
                        memo[op] = count(library.forms[op].body, (*stack, op))
                    own += memo[op]
                return own
        return 1

    return count(expr, ())
