"""Expressions: compiled callables agree with the reference tree walk, the primitives mean
what docs/language.md says, and runtime faults are user errors with position and bindings."""

from __future__ import annotations

import math

import pytest
from conftest import ROVER_SKILLS, expr, kb_from
from hypothesis import given, settings
from hypothesis import strategies as st

from pug.errors import PugError
from pug.expr import FunctionLibrary, RuntimeFault, _without_unread_temporaries, compile_expr, evaluate


@pytest.fixture(scope="module")
def library():
    return FunctionLibrary(kb_from(ROVER_SKILLS).functions)


def both(text, env, library=None):
    e = expr(text)
    lib = library or FunctionLibrary({})
    return compile_expr(e, lib)(env), evaluate(e, env, lib)


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("(+)", 0),
        ("(+ 1 2 3.5)", 6.5),
        ("(- 4)", -4),
        ("(- 10 1 2)", 7),
        ("(* 2 3 4)", 24),
        ("(/ 2.0)", 0.5),
        ("(/ 12 3 2)", 2.0),
        ("(< 1 2)", True),
        ("(>= 1 2)", False),
        ("(= 2 2.0)", True),
        ("(/= 2 3)", True),
        ("(and 1 0)", 0),
        ("(or 0 3)", 3),
        ("(not 0)", True),
        ("(if (> 2 1) 10 20)", 10),
        ("(cond ((> 1 2) 1.0) ((= 1 1) 2.0) (t 3.0))", 2.0),
        ("(cond ((> 1 2) 1.0) (t 3.0))", 3.0),
        ("(abs -2.5)", 2.5),
        ("(min 3 1 2)", 1),
        ("(max 3 1 2)", 3),
        ("(sqrt 9.0)", 3.0),
        ("(expt 2 10)", 1024.0),
        ("(cosd 60.0)", 0.5),
        ("(sind 30.0)", 0.5),
        ("(atan2d 1.0 1.0)", 45.0),
        ("(degrees (radians 90.0))", 90.0),
        ("(cos (radians 180.0))", -1.0),
        ("(wrap180 270.0)", -90.0),
        ("(wrap180 -180.0)", 180.0),
        ("(sign -3)", -1.0),
        ("(clamp 5 0 1)", 1),
        ("(floor 2.7)", 2),
        ("(log (exp 2.0))", 2.0),
    ],
)
def test_primitives(text, value):
    compiled, walked = both(text, {})
    assert compiled == pytest.approx(value)
    assert walked == pytest.approx(value)


def test_variables_symbols_and_mismatch():
    compiled, walked = both("(* ?x $MISMATCH)", {"x": 4.0, "$MISMATCH": 0.25})
    assert compiled == walked == 1.0
    assert both("(= ?k target)", {"k": "target"}) == (True, True)


def test_user_functions(library):
    # the rover's *dd: moving 0.1 straight at an object 3 away brings it 0.1 closer
    assert both("(*dd 3.0 0.0 0.1)", {}, library) == (pytest.approx(-0.1), pytest.approx(-0.1))
    assert both("(*da 3.0 0.0 0.1)", {}, library) == (pytest.approx(0.0), pytest.approx(0.0))


ROVER_EXPRS = [
    "(cond ((> ?b 10.0) 0.0) ((<= ?b 0.0) 1.0) (t (/ (- 10.0 ?b) 10.0)))",
    "(- 0.0 (*dd ?d ?a 0.1))",
    "(*da ?d ?a ?m)",
    "(cond ((<= ?a 0.0) 0.0) ((>= ?a 5.0) 1.0) (t (/ ?a 5.0)))",
    "(- 1.0 (/ (abs (* ?d (sind ?a))) (+ 0.15 0.3 0.15)))",
    "(and (> ?d 0.5) (or (< ?a -90.0) (> ?a 90.0)))",
    "(max 0.0 (min 1.0 (/ ?b 10.0)))",
    "(- (max ?b ?d) (min ?a ?m))",
    "(max ?b ?d ?a)",
]


@settings(max_examples=300, deadline=None)
@given(
    text=st.sampled_from(ROVER_EXPRS),
    b=st.floats(-20.0, 20.0),
    d=st.floats(0.01, 15.0),
    a=st.floats(-180.0, 180.0),
    m=st.floats(-0.1, 0.1),
)
def test_compiled_agrees_with_the_walk(library, text, b, d, a, m):
    env = {"b": b, "d": d, "a": a, "m": m}
    compiled, walked = both(text, env, library)
    if isinstance(walked, float):
        assert compiled == pytest.approx(walked, rel=1e-12, abs=1e-12)
    else:
        assert compiled == walked


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("(/ 1.0 (- ?x ?x))", "division by zero"),
        ("(sqrt (- 0.0 ?x))", "undefined"),
        ("(log (- ?x 2.0))", "undefined"),
        ("(cond ((> ?x 5.0) 1.0))", "no cond clause applies"),
    ],
)
def test_runtime_faults_name_the_place_and_the_bindings(text, message):
    e = expr(text, file="kb.pug")
    fn = compile_expr(e, FunctionLibrary({}))
    with pytest.raises(RuntimeFault) as caught:
        fn({"x": 1.0})
    err = caught.value
    assert isinstance(err, PugError)
    assert message in err.message
    assert "?x=1" in err.message
    assert err.span is not None and err.span.file == "kb.pug" and err.span.line == 1


def test_nan_is_a_fault():
    fn = compile_expr(expr("(* ?x 0.0)"), FunctionLibrary({}))
    with pytest.raises(RuntimeFault, match="NaN"):
        fn({"x": math.inf})


def test_unbound_variable_is_a_fault():
    with pytest.raises(RuntimeFault, match=r"\?y is not bound"):
        evaluate(expr("(+ ?y 1)"), {})


def test_compiled_code_never_contains_user_text():
    """A symbol that looks like Python stays a quoted constant, never code."""
    e = expr("(= ?k __import__)")
    fn = compile_expr(e, FunctionLibrary({}))
    assert fn({"k": "__import__"}) is True
    assert fn({"k": "os"}) is False


# ---------------------------------------------------------------- common sub-expressions

_LEAVES = st.sampled_from(["?x", "?y", "0.0", "1.0", "2.5", "-3.0"])


def _grow(children):
    one = st.sampled_from(["abs", "sqrt", "log", "asind", "-", "sind"])
    two = st.sampled_from(["+", "-", "*", "/", "min", "max", "<", ">="])
    return st.one_of(
        st.tuples(one, children).map(lambda t: f"({t[0]} {t[1]})"),
        st.tuples(two, children, children).map(lambda t: f"({t[0]} {t[1]} {t[2]})"),
        st.tuples(children, children, children).map(lambda t: f"(if (> {t[0]} 0.0) {t[1]} {t[2]})"),
        st.tuples(children, children, children).map(lambda t: f"(cond ((< {t[0]} 1.0) {t[1]}) (t {t[2]}))"),
        st.tuples(children, children).map(lambda t: f"(and (> {t[0]} 0.0) (< {t[1]} 2.0))"),
    )


_PIECES = st.recursive(_LEAVES, _grow, max_leaves=6)


@settings(max_examples=400, deadline=None)
@given(
    pool=st.lists(_PIECES, min_size=1, max_size=3),
    shape=st.lists(st.integers(0, 2), min_size=3, max_size=3),
    x=st.sampled_from([0.0, 1.0, -1.0, 0.5, 4.0, 1e-300]),
    y=st.sampled_from([0.0, 2.0, -0.25, 3.0]),
)
def test_shared_sub_expressions_are_computed_once_and_never_where_the_walk_would_not(pool, shape, x, y):
    """Random expressions built from a few repeated pieces, some inside guards
    (if, cond, and): the compiled code, which reads a repeated piece from a temporary
    once it has certainly been computed, gives the walk's value, and faults exactly
    when the walk does (a piece that faults only when a guard lets it run)."""
    a, b, c = (pool[k % len(pool)] for k in shape)
    texts = [
        f"(+ {a} (if (> {b} 0.0) (/ {a} {b}) {c}))",
        f"(cond ((> {a} 0.0) (* {a} {b})) ((< {b} {c}) (- {b} {a})) (t (max {c} {a})))",
        f"(min (* {a} {a}) (+ {b} {a}))",
        f"(* (cond ((< {a} 1.0) {b}) ((> {c} 0.0) {a}) (t 1.0)) {c})",
    ]
    lib = FunctionLibrary({})
    for text in texts:
        e = expr(text)
        env = {"x": x, "y": y}
        try:
            walked = evaluate(e, env, lib)
        except RuntimeFault:
            with pytest.raises(RuntimeFault):
                compile_expr(e, lib)(env)
            continue
        compiled = compile_expr(e, lib)(env)
        assert compiled == walked or (compiled == pytest.approx(walked, rel=1e-12, abs=1e-300))


def test_a_repeated_call_is_evaluated_once():
    calls = []
    lib = FunctionLibrary({})
    lib.compiled["*probe"] = lambda v: calls.append(v) or v * 2.0
    e = expr("(+ (*probe ?x) (* (*probe ?x) (*probe ?x)) (if (> ?x 0.0) (*probe ?x) 0.0))")
    assert compile_expr(e, lib)({"x": 1.5}) == 3.0 + 9.0 + 3.0
    assert calls == [1.5]


def test_a_temporary_nothing_reads_is_not_assigned():
    source = "def f(x):\n    return (_t1 := x * 2.0) + (_t2 := x * 3.0) + _t2 + (_t12 := x)\n"
    assert _without_unread_temporaries(source) == "def f(x):\n    return (x * 2.0) + (_t2 := x * 3.0) + _t2 + (x)\n"


def test_user_text_never_becomes_generated_code(tmp_path, monkeypatch):
    # strings and symbols reach the generated code as constants, never as source text
    monkeypatch.chdir(tmp_path)
    payload = "\"x') or __import__('pathlib').Path('pwned').touch() or ('\""
    for text in (f"(= ?s {payload})", f"(if (= ?s {payload}) 1.0 0.0)"):
        compiled, walked = both(text, {"s": "x"})
        assert compiled == walked and not (tmp_path / "pwned").exists()
