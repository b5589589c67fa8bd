"""Issue 9, case 1: the learner decides from the expressions. Interval enclosures of
pug expressions (pug/learn/interval.py) hold every value the expression takes on a box,
their gradients bound its change, and the branch and bound built on them
(`analyse.bound`, `analyse.maximise`) finds maxima a grid of probes misses and proves
"nothing gains" where the bounds show it."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from pug.errors import PugError
from pug.expr import FUNCTIONS, PRIMITIVES, FunctionLibrary, compile_expr
from pug.learn import analyse, interval
from pug.syntax import ast

X, Y = ast.Var("x"), ast.Var("y")
LIBRARY = FunctionLibrary(
    {
        "sq": ast.Function("sq", ("u",), ast.Call("*", (ast.Var("u"), ast.Var("u")))),
        "lean": ast.Function(
            "lean",
            ("u", "v"),
            ast.Cond(
                (
                    ast.CondClause(ast.Call("<=", (ast.Var("u"), ast.Num(0.0))), ast.Num(0.0)),
                    ast.CondClause(
                        ast.Sym("t"), ast.Call("-", (ast.Var("u"), ast.Call("*", (ast.Num(2.0), ast.Var("v")))))
                    ),
                )
            ),
        ),
    }
)


def call(op: str, *args) -> ast.Call:
    return ast.Call(op, tuple(args))


def num(v: float) -> ast.Num:
    return ast.Num(float(v))


# ---------------------------------------------------------------- random expressions

UNARY = sorted(op for op, (lo, _hi, _) in FUNCTIONS.items() if lo == 1 and op not in ("min", "max"))
BINARY = ["+", "-", "*", "/", "min", "max", "expt", "atan2", "atan2d"]
TESTS = ["<", "<=", ">", ">=", "=", "/="]

leaves = st.one_of(
    st.just(X),
    st.just(Y),
    st.floats(-4.0, 4.0, allow_nan=False).map(lambda v: num(round(v, 2))),
    st.sampled_from([num(0.0), num(1.0), num(2.0), num(0.5)]),
)


def _grow(children):
    return st.one_of(
        st.builds(lambda op, a: call(op, a), st.sampled_from(UNARY), children),
        st.builds(lambda op, a, b: call(op, a, b), st.sampled_from(BINARY), children, children),
        st.builds(lambda a, b, c: call("clamp", a, b, c), children, children, children),
        st.builds(lambda a, b, c: call("+", a, b, c), children, children, children),
        st.builds(
            lambda op, a, b, c, d: ast.Cond((ast.CondClause(call(op, a, b), c), ast.CondClause(ast.Sym("t"), d))),
            st.sampled_from(TESTS),
            children,
            children,
            children,
            children,
        ),
        st.builds(
            lambda a, b, c: ast.Cond((ast.CondClause(call("<=", a, num(0.5)), b), ast.CondClause(ast.Sym("t"), c))),
            st.sampled_from([X, Y]),
            children,
            children,
        ),
        st.builds(lambda a, b, c: call("if", call(">", a, b), c, a), children, children, children),
        st.builds(
            lambda a, b: call("if", call("and", call("<", a, b), call("not", call("=", a, b))), a, b),
            children,
            children,
        ),
        st.builds(lambda a: call("sq", a), children),
        st.builds(lambda a, b: call("lean", a, b), children, children),
    )


expressions = st.recursive(leaves, _grow, max_leaves=8)


@st.composite
def boxes(draw):
    out = {}
    for name in ("x", "y"):
        lo = draw(st.floats(-6.0, 6.0, allow_nan=False))
        width = draw(st.sampled_from([0.0, 1e-3, 0.1, 1.0, 5.0]))
        out[name] = (lo, lo + width)
    return out


def _value(fn, env) -> float | None:
    try:
        v = fn(env)
    except (PugError, ArithmeticError, ValueError, TypeError):
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return None
    return float(v)


def _env(box, grads: bool) -> dict:
    names = sorted(box)
    units = [tuple((1.0, 1.0) if j == i else (0.0, 0.0) for j in range(len(names))) for i in range(len(names))]
    return {n: (box[n], units[i] if grads else ()) for i, n in enumerate(names)}


def _points(box, fractions):
    return [{n: lo + f[i] * (hi - lo) for i, (n, (lo, hi)) in enumerate(sorted(box.items()))} for f in fractions]


fractions = st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)), min_size=2, max_size=8).map(
    lambda fs: [(0.0, 0.0), (1.0, 1.0), (0.5, 0.5), *fs]
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(expressions, boxes(), fractions)
def test_every_point_value_lies_in_the_enclosure(expr, box, fs):
    """The enclosure holds the value at every point of the box where it has one."""
    fn = compile_expr(expr, LIBRARY)
    value, _ = interval.enclosure(expr, LIBRARY)(_env(box, grads=True))
    for point in _points(box, fs):
        v = _value(fn, point)
        if v is None:
            continue
        enclosed = interval.number(value) if value is not None else None
        assert enclosed is not None, f"{expr}: no value on the box, yet {v} at {point}"
        assert enclosed[0] <= v <= enclosed[1], f"{expr}: {v} at {point} outside {enclosed}"


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(expressions, boxes(), fractions)
def test_a_known_gradient_bounds_every_change_across_the_box(expr, box, fs):
    """The mean-value property the branch and bound relies on: where a gradient is
    given, f(q) - f(p) lies in grad . (q - p) for any two points of the box."""
    fn = compile_expr(expr, LIBRARY)
    _, grad = interval.enclosure(expr, LIBRARY)(_env(box, grads=True))
    assume(grad)
    points = [(p, _value(fn, p)) for p in _points(box, fs)]
    points = [(p, v) for p, v in points if v is not None]
    for p, fp in points:
        for q, fq in points:
            change = (0.0, 0.0)
            for i, name in enumerate(sorted(box)):
                change = interval.add(change, interval.mul(grad[i], (q[name] - p[name], q[name] - p[name])))
            slack = 1e-9 * (1.0 + abs(fp) + abs(fq))
            assert change[0] - slack <= fq - fp <= change[1] + slack, f"{expr}: {p} -> {q}"


def test_every_operator_of_the_language_has_an_enclosure():
    """A new primitive in pug/expr.py must get an enclosure too."""
    for op, (lo, hi) in PRIMITIVES.items():
        expr = call(op, *[num(0.25)] * (max(lo, 2) if hi is None else lo))
        value, _ = interval.enclosure(expr, LIBRARY)({})
        assert value is not None, op


@pytest.mark.parametrize(
    ("expr", "box", "inside"),
    [
        (call("sind", X), {"x": (80.0, 100.0)}, (math.sin(math.radians(80.0)), 1.0)),  # a peak inside
        (call("cos", X), {"x": (3.0, 3.3)}, (-1.0, math.cos(3.3))),  # a trough inside
        (call("atan2", Y, X), {"x": (-1.0, -0.5), "y": (-0.1, 0.1)}, (-math.pi, math.pi)),  # the cut
        (call("/", num(1.0), X), {"x": (-1.0, 1.0)}, (-math.inf, math.inf)),  # a pole
        (call("sqrt", X), {"x": (-4.0, 4.0)}, (0.0, 2.0)),  # only where it is defined
        (call("wrap180", X), {"x": (170.0, 175.0)}, (170.0, 175.0)),
    ],
)
def test_enclosures_of_library_functions_are_tight_where_they_can_be(expr, box, inside):
    value, _ = interval.enclosure(expr, LIBRARY)(_env(box, grads=False))
    assert value[0] <= inside[0] and value[1] >= inside[1]
    assert value[0] >= inside[0] - 1e-9 and value[1] <= inside[1] + 1e-9


def test_no_value_where_every_point_faults():
    assert interval.enclosure(call("sqrt", X), LIBRARY)(_env({"x": (-3.0, -1.0)}, False))[0] is None
    assert interval.enclosure(call("log", X), LIBRARY)(_env({"x": (-3.0, 0.0)}, False))[0] is None


# ---------------------------------------------------------------- the branch and bound

# a spike 1 high and 0.001 wide at 0.3141, 0 elsewhere on [0, 1]
SPIKE = call("max", num(0.0), call("-", num(1.0), call("/", call("abs", call("-", X, num(0.3141))), num(0.0005))))


def test_branch_and_bound_finds_a_narrow_peak_a_grid_misses():
    fn = compile_expr(SPIKE, LIBRARY)
    box, env = {"x": (0.0, 1.0)}, {"x": 0.0}
    grid, _ = analyse._ascend(fn, env, ["x"], box)  # the grid-and-golden search on its own
    assert grid == 0.0
    lower, upper = analyse.bound(fn, box, env)
    assert lower == pytest.approx(1.0, abs=1e-6)
    assert lower <= upper <= lower * (1 + analyse.GAP)  # and proven: nothing much higher
    assert analyse.maximise(fn, box, env) == pytest.approx(1.0, abs=1e-6)


def test_the_maximum_is_found_where_the_local_ascent_does_not_look():
    """Both factors negative beats both positive: 2.3 at x = -90, y = -3 (a corner
    the local ascent from the current state does not reach)."""
    expr = call("*", call("sind", X), call("-", num(2.0), call("abs", call("-", Y, num(1.3)))))
    fn = compile_expr(expr, LIBRARY)
    box = {"x": (-200.0, 200.0), "y": (-3.0, 3.0)}
    assert analyse._ascend(fn, {"x": 0.0, "y": 0.0}, ["x", "y"], box)[0] < 2.0 + 1e-6
    lower, upper = analyse.bound(fn, box, {"x": 0.0, "y": 0.0})
    assert lower == pytest.approx(2.3, rel=1e-6)
    assert 2.3 <= upper <= 2.3 * (1 + analyse.GAP)


def test_nothing_gains_is_proven_where_the_bounds_show_it():
    """x(1 - x) - 1/4 is at most 0 on [0, 1], touching it only at 1/2: the upper bound
    settles at EPS or below, a proof and not a search that found nothing."""
    fn = compile_expr(call("-", call("*", X, call("-", num(1.0), X)), num(0.25)), LIBRARY)
    lower, upper = analyse.bound(fn, {"x": (0.0, 1.0)}, {"x": 0.9})
    assert lower == pytest.approx(0.0, abs=1e-9)
    assert upper <= analyse.EPS


def test_a_gate_shut_everywhere_is_proven_shut():
    """A pump behind a valve the range keeps closed gains nothing, proven at once: the
    gain is monotone in the flow, so the box shrinks to its best face."""
    gain = call("*", num(2.0), ast.Var("f"), ast.Var("o"))
    fn = compile_expr(gain, LIBRARY)
    lower, upper = analyse.bound(fn, {"f": (0.0, 1.0), "o": (0.0, 0.0)}, {"f": 0.0, "o": 0.0})
    assert lower == 0.0 and upper <= analyse.EPS


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(expressions, boxes(), fractions)
def test_the_bound_holds_every_value_and_the_maximum_is_one_of_them(expr, box, fs):
    fn = compile_expr(expr, LIBRARY)
    env = {n: lo for n, (lo, _) in box.items()}
    lower, upper = analyse.bound(fn, box, env)
    for point in _points(box, fs):
        v = _value(fn, point)
        if v is not None:
            assert v <= upper + 1e-9 * (1 + abs(v)), f"{expr}: {v} at {point} above {upper}"
    assert lower <= upper


# ---------------------------------------------------------------- the product's corners

ends = st.one_of(
    st.sampled_from([0.0, -0.0, 1.0, -1.0, math.inf, -math.inf, 5e-324, -5e-324, 1e-200, -1e-200, 1e300, -1e300]),
    st.floats(allow_nan=False),
)
intervals = st.tuples(ends, ends).map(lambda p: (min(p), max(p)))


def _four_corners(a, b):
    """The product's definition: the hull of the four corner products (0 x inf = 0),
    one ulp outward, the two special cases first."""
    if a[0] >= 0.0 and b[0] >= 0.0 and a[1] < math.inf and b[1] < math.inf:
        return interval._out(a[0] * b[0], a[1] * b[1])
    if b[0] == b[1] and math.isfinite(b[0]):
        ends = sorted((interval._m(a[0], b[0]), interval._m(a[1], b[0])))
        return interval._out(*ends)
    if a == interval.ZERO or b == interval.ZERO:
        return interval.ZERO
    p = [interval._m(x, y) for x in a for y in b]
    return interval._out(min(p), max(p))


@settings(max_examples=3000, deadline=None)
@given(intervals, intervals)
def test_a_product_picked_by_signs_is_the_hull_of_its_four_corners_bit_for_bit(a, b):
    """`mul` picks the extreme corners by the ends' signs (the hot path of every
    gradient); it must give the four corners' hull exactly, zeros' signs, infinities
    and underflow included, or the learner's decisions would drift."""
    got, want = interval.mul(a, b), _four_corners(a, b)
    assert [x.hex() for x in got] == [x.hex() for x in want], (a, b, got, want)


def _quotients(a, b):
    """The quotient's definition: None for a divisor of exactly 0, the whole line for
    one holding 0, else the hull of the corners' quotients (inf / inf left out, and
    the whole line if that leaves fewer than four or any is NaN), one ulp outward."""
    if b[0] == 0.0 == b[1]:
        return None
    if b[0] <= 0.0 <= b[1]:
        return interval.WHOLE
    q = [x / y for x in a for y in b if not (math.isinf(x) and math.isinf(y))]
    if len(q) < 4 or any(v != v for v in q):
        return interval.WHOLE
    return interval._out(min(q), max(q))


@settings(max_examples=3000, deadline=None)
@given(intervals, intervals)
def test_a_quotient_of_finite_ends_is_the_hull_of_its_four_corners_bit_for_bit(a, b):
    got, want = interval.div(a, b), _quotients(a, b)
    assert (got is None) == (want is None)
    if got is not None:
        assert [x.hex() for x in got] == [x.hex() for x in want], (a, b, got, want)
