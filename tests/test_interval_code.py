"""Issue 11: the learner's interval enclosures run as generated code
(`interval.enclosure`); the closure tree (`interval.reference_enclosure`) states them
plainly. The two must agree bit for bit — values, gradients, faults — or the branch
and bound would split other boxes and learn other knowledge."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_interval import LIBRARY, X, Y, _env, boxes, call, expressions, num

from pug.learn import interval
from pug.syntax import ast


def _both(expr, env):
    return repr(interval.enclosure(expr, LIBRARY)(env)), repr(interval.reference_enclosure(expr, LIBRARY)(env))


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(expressions, boxes(), st.booleans())
def test_generated_enclosure_equals_the_closure_tree(expr, box, grads):
    generated, reference = _both(expr, _env(box, grads))
    assert generated == reference, expr


def test_signed_zeros_and_repeats_are_kept_apart():
    """A sub-expression met twice is computed once, but 0.0 and -0.0 are not the same
    sub-expression (they are equal as numbers, and atan2 tells them apart)."""
    env = _env({"x": (0.0, 0.0), "y": (0.0, 0.0)}, True)
    expr = call("+", call("atan2", num(0.0), ast.Num(-0.0)), call("atan2", num(0.0), num(0.0)))
    generated, reference = _both(expr, env)
    assert generated == reference
    assert interval.number(interval.enclosure(expr, LIBRARY)(env)[0])[1] > 3.0  # pi + 0


def test_symbols_and_faults_pass_through_as_in_the_tree():
    env = _env({"x": (-1.0, 1.0), "y": (2.0, 3.0)}, True)
    env["s"] = ("red", ())
    for expr in (
        call("sqrt", call("-", X, num(5.0))),  # every point faults
        call("+", ast.Var("s"), X),  # a symbol in arithmetic
        call("=", ast.Var("s"), ast.Sym("red")),
        call("not", call("<", X, Y)),
        call("and", call("<", X, Y), call(">", X, num(0.0))),
        call("lean", X, call("sq", Y)),
        call("max", X, Y, call("sq", X)),
        call("/", num(1.0), call("-", X, X)),
        ast.Var("missing"),
    ):
        generated, reference = _both(expr, env)
        assert generated == reference, expr
