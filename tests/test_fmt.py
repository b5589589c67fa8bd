"""The printer and `pug fmt`: parse(print(x)) == x for bundled files and generated ASTs,
formatting is idempotent and keeps every comment, `fmt --check` and atomic writes."""

from __future__ import annotations

import os
import re
import textwrap
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pug.fmt import format_text, write_atomic
from pug.session import bundled
from pug.syntax import ast
from pug.syntax.loader import parse_file, parse_text
from pug.syntax.printer import number_text, print_form, print_forms, to_sexpr
from pug.syntax.reader import parser, read
from pug.syntax.sexpr import Atom

BUNDLED = sorted([*bundled("kb").glob("*.pug"), *bundled("scenarios").glob("*.pug")])
IDS = [f"{p.parent.name}/{p.name}" for p in BUNDLED]


def shape(items):
    """S-expressions without positions: what formatting must not change."""
    return [(i.kind, i.text) if isinstance(i, Atom) else shape(i.items) for i in items]


def comments_of(text: str) -> list[str]:
    return sorted(c.text for c in read(text)[1])


# ---------------------------------------------------------------- bundled files


@pytest.mark.parametrize("path", BUNDLED, ids=IDS)
def test_print_then_parse_gives_the_same_forms(path):
    module, _ = parse_file(path)
    again = parse_text(print_forms(module.forms), "printed.pug")
    assert again.forms == module.forms


@pytest.mark.parametrize("path", BUNDLED, ids=IDS)
def test_each_form_prints_canonically_once(path):
    module, _ = parse_file(path)
    for form in module.forms:
        text = print_form(form)
        assert print_form(parse_text(text).forms[0]) == text


@pytest.mark.parametrize("path", BUNDLED, ids=IDS)
def test_fmt_is_idempotent_and_keeps_comments(path):
    text = path.read_text(encoding="utf-8")
    once = format_text(text, str(path))
    assert format_text(once, str(path)) == once
    assert comments_of(once) == comments_of(text)
    assert shape(read(once)[0]) == shape(read(text)[0])


@pytest.mark.parametrize("path", BUNDLED, ids=IDS)
def test_fmt_check_passes_on_bundled_files(path, pug_cli):
    ran = pug_cli("fmt", "--check", path)
    assert ran.code == 0, ran.stderr


# ---------------------------------------------------------------- comments in awkward places

AWKWARD = """\
;;; a header

; before the first form
(concept (a ^id ?x) ; after the head
  ; on its own line before a field
  :elements ((robot ^id ?x) ; end of an element
             ; own line inside a list
             (object ^id ?o
                     ; before a closing paren
                     ))
  :veracity (cond ((> ?x 1.0) 0.0) ; clause one
                  (t 1.0) ; clause two
                  ; last in the cond
                  ) ; after the veracity
  ; before the form closes
  ) ; after the form
(control robot ^move-rate :max 0.1) ; a declaration
(control robot ^turn-rate :max 5.0)


; two blank lines above
(function f (?x) ; after the parameters
  ; before the body
  (+ ?x 1))
( ; before a form's keyword
 skill (s ?r) :control ((robot ^id ?r ^move-rate + ; inside a control
 )) :target (a ^id ?r))
(include "x.pug") ; end
; at the end of the file
"""


def test_fmt_keeps_comments_in_awkward_places():
    once = format_text(AWKWARD, "awkward.pug")
    assert format_text(once, "awkward.pug") == once
    assert comments_of(once) == comments_of(AWKWARD)
    assert shape(read(once)[0]) == shape(read(AWKWARD)[0])
    assert "(control robot ^move-rate :max 0.1)  ; a declaration\n(control robot ^turn-rate :max 5.0)\n" in once
    assert "  :elements ((robot ^id ?x)  ; end of an element\n" in once


def test_fmt_layout_of_a_plain_form():
    text = (
        "(concept (robot-at ^id (?r ?o)) :elements ((robot ^id ?r) (object ^id ?o ^distance ?d))"
        " :veracity (cond ((< ?d 1.0) 1.0) (t 0.0)))\n"
    )
    assert format_text(text, "f.pug") == textwrap.dedent("""\
        (concept (robot-at ^id (?r ?o))
          :elements ((robot ^id ?r) (object ^id ?o ^distance ?d))
          :veracity (cond ((< ?d 1.0) 1.0) (t 0.0)))
        """)


def test_fmt_breaks_long_values_with_items_aligned():
    text = (
        "(concept (c ^id (?r ?o)) :elements ((robot ^id ?r ^radius ?rr ^x ?x ^y ?y ^heading ?h)"
        " (object ^id ?o ^type target ^distance ?d ^radius ?or)))"
    )
    out = format_text(text, "f.pug")
    assert out == textwrap.dedent("""\
        (concept (c ^id (?r ?o))
          :elements ((robot ^id ?r ^radius ?rr ^x ?x ^y ?y ^heading ?h)
                     (object ^id ?o ^type target ^distance ?d ^radius ?or)))
        """)
    assert max(len(line) for line in out.splitlines()) <= 88


_ATOMS = st.sampled_from(
    ["a", "?x", "^id", ":elements", "1.0", "-2", "1e-05", '"s t"', "robot-at", "*dd", "<=", "+", "-", "t", "not"]
    + ["a-rather-long-symbol-name-to-force-line-breaks-0123", "another-long-name-for-the-width-xyz"]
)
_SEPARATORS = st.sampled_from([" ", " ", " ", "\n", "\n  ", " ; c\n", "\n; c\n", "  ;; c\n   ", "\n\n"])


def _sexprs(depth: int):
    if depth == 0:
        return _ATOMS
    return st.one_of(_ATOMS, st.lists(st.deferred(lambda: _sexprs(depth - 1)), max_size=6).map(lambda x: ("L", x)))


@st.composite
def commented_text(draw):
    """Random S-expression text with comments and line breaks between any two tokens."""
    out: list[str] = []
    serial = iter(range(1, 10_000))

    def sep() -> str:
        s = draw(_SEPARATORS)
        return s.replace("; c", f"; c{next(serial)}") if ";" in s else s

    def emit(x) -> None:
        if isinstance(x, tuple):
            out.append("(")
            for i, y in enumerate(x[1]):
                if i or draw(st.booleans()):
                    out.append(sep())
                emit(y)
            if draw(st.booleans()):
                out.append(sep())
            out.append(")")
        else:
            out.append(x)

    keywords = st.sampled_from(["concept", "skill", "control", "function", "include", "other"])
    for keyword, body in draw(st.lists(st.tuples(keywords, st.lists(_sexprs(3), max_size=7)), min_size=1, max_size=3)):
        out.append(sep())
        emit(("L", [keyword, *body]))
    out.append(sep())
    return "".join(out)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(commented_text())
def test_fmt_property_idempotent_keeps_comments_and_structure(text):
    once = format_text(text, "f.pug")
    assert format_text(once, "f.pug") == once
    assert comments_of(once) == comments_of(text)
    assert shape(read(once)[0]) == shape(read(text)[0])


# ---------------------------------------------------------------- generated ASTs

_SYMBOL = re.compile(next(t.pattern.to_regexp() for t in parser().terminals if t.name == "SYMBOL"))
_LOWER = "abcdefghijklmnopqrstuvwxyz"
_NAME = st.builds(lambda a, b: a + b, st.sampled_from(_LOWER), st.text(_LOWER + "0123456789-", max_size=6))
_SPECIAL = ["*dd", "*da", "<=", ">=", "+", "-", "/=", "robot-at", "$MISMATCH", "t", "target", "R1", "x2", "-x", "+y"]
SYMBOLS = st.one_of(
    st.sampled_from(_SPECIAL),
    st.builds(
        lambda a, b: a + b,
        st.sampled_from(_LOWER + "ABCXYZ*<>=/$_!&%"),
        st.text(_LOWER + "0123456789*<>=/+._!&%-", max_size=7),
    ),
)
OPERATORS = SYMBOLS.filter(lambda s: s != "cond")  # (cond ...) is the conditional form
VARS = _NAME
ATTRS = _NAME
NUMBERS = st.one_of(
    st.integers(min_value=-(10**12), max_value=10**12),
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([-2.0, 0.5, 1e-05, -3.5e20, 1.0, 0.0]),
)
TEXT = st.text(st.characters(blacklist_categories=("Cs",)), max_size=8)


def nums():
    return NUMBERS.map(ast.Num)


def terms():
    """What a matched pattern's slot may hold: a variable or a constant."""
    return st.one_of(VARS.map(ast.Var), SYMBOLS.map(ast.Sym), nums(), TEXT.map(ast.Str))


def exprs():
    leaves = terms()
    return st.recursive(
        leaves,
        lambda inner: st.one_of(
            st.builds(ast.Call, OPERATORS, st.lists(inner, max_size=4).map(tuple)),
            st.builds(ast.Cond, st.lists(st.builds(ast.CondClause, inner, inner), min_size=1, max_size=3).map(tuple)),
        ),
        max_leaves=8,
    )


def _slots(values, min_size=0):
    return st.lists(st.tuples(ATTRS, values), min_size=min_size, max_size=4, unique_by=lambda t: t[0]).map(
        lambda pairs: tuple(ast.Slot(a, v) for a, v in pairs)
    )


def match_patterns():
    values = st.one_of(terms(), st.lists(terms(), max_size=3).map(lambda x: ast.Tuple(tuple(x))))
    return st.builds(ast.Pattern, SYMBOLS, _slots(values))


def expr_patterns():
    return st.builds(ast.Pattern, SYMBOLS, _slots(exprs()))


def conditions():
    return st.one_of(match_patterns(), match_patterns().map(ast.Not))


def heads():
    return st.builds(
        ast.Head, SYMBOLS, st.lists(st.one_of(VARS.map(ast.Var), SYMBOLS.map(ast.Sym)), max_size=3).map(tuple)
    )


def binds():
    return st.lists(st.builds(ast.Bind, VARS, exprs()), max_size=2).map(tuple)


def tuples(strategy, min_size=0, max_size=3):
    return st.lists(strategy, min_size=min_size, max_size=max_size).map(tuple)


CONCEPTS = st.builds(
    ast.Concept,
    head=match_patterns(),
    elements=tuples(match_patterns(), min_size=1),
    conditions=tuples(conditions()),
    binds=binds(),
    veracity=st.one_of(st.none(), exprs()),
)
SKILLS = st.builds(
    ast.Skill,
    head=heads(),
    elements=tuples(match_patterns()),
    conditions=tuples(conditions()),
    binds=binds(),
    control=tuples(expr_patterns(), min_size=1),
    target=conditions(),
)
PROCESSES = st.builds(
    ast.Process,
    head=heads(),
    elements=tuples(match_patterns()),
    conditions=tuples(conditions()),
    binds=binds(),
    changes=tuples(expr_patterns()),
)
MOTIVES = st.builds(
    ast.Motive,
    head=match_patterns(),
    elements=tuples(match_patterns()),
    conditions=tuples(conditions()),
    binds=binds(),
    function=exprs(),
    type=st.sampled_from(["achievement", "maintenance"]),
)
FUNCTIONS = st.builds(ast.Function, SYMBOLS, st.lists(VARS, unique=True, max_size=3).map(tuple), exprs())
CONTROLS = st.builds(
    ast.Control, SYMBOLS, ATTRS, st.floats(min_value=1e-6, max_value=1e6, allow_nan=False, allow_infinity=False)
)
CONSTANT_PATTERNS = st.builds(
    ast.Pattern,
    SYMBOLS,
    _slots(
        st.one_of(
            SYMBOLS.map(ast.Sym), nums(), st.lists(SYMBOLS.map(ast.Sym), max_size=2).map(lambda x: ast.Tuple(tuple(x)))
        )
    ),
)
SCENARIOS = st.builds(
    ast.Scenario,
    name=SYMBOLS,
    world=SYMBOLS,
    entities=tuples(CONSTANT_PATTERNS),
    goals=tuples(conditions(), min_size=1),  # an empty :goals is an error
    max_cycles=st.one_of(st.none(), st.integers(min_value=1, max_value=10**6)),
    threshold=st.one_of(st.none(), st.floats(min_value=0.01, max_value=1.0)),
)
INCLUDES = st.builds(ast.Include, TEXT)
FORMS = st.one_of(CONCEPTS, SKILLS, PROCESSES, MOTIVES, FUNCTIONS, CONTROLS, SCENARIOS, INCLUDES)


@settings(max_examples=75, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(FORMS, min_size=1, max_size=4))
def test_property_print_then_parse_is_identity(forms):
    for form in forms:  # the generators make only symbols the grammar reads back as symbols
        assert all(_SYMBOL.fullmatch(a.text) for a in _atoms(to_sexpr(form)) if a.kind == "symbol")
    text = print_forms(forms)
    assert parse_text(text, "generated.pug").forms == tuple(forms)
    assert format_text(text, "generated.pug") == text  # printed text is already canonical


def _atoms(node):
    if isinstance(node, Atom):
        yield node
    else:
        for item in node.items:
            yield from _atoms(item)


@given(NUMBERS)
def test_numbers_print_and_read_back(value):
    text = number_text(value)
    (atom,), _ = read(text)
    assert atom.kind == "number"
    assert parse_text(f"(function f () {text})").forms[0].body.value == value


def test_number_text_rejects_non_finite():
    with pytest.raises(ValueError):
        number_text(float("inf"))


# ---------------------------------------------------------------- the command


def test_fmt_check_reports_a_non_canonical_file(tmp_path, pug_cli):
    path = tmp_path / "messy.pug"
    path.write_text("(control robot   ^move-rate :max 0.1)\n", encoding="utf-8")
    ran = pug_cli("fmt", "--check", path)
    assert ran.code == 1
    assert "would reformat" in ran.stderr
    assert path.read_text(encoding="utf-8") == "(control robot   ^move-rate :max 0.1)\n"  # untouched


def test_fmt_rewrites_and_then_checks_clean(tmp_path, pug_cli):
    path = tmp_path / "messy.pug"
    path.write_text("; keep me\n(concept (a ^id ?x)   :elements ((robot ^id ?x)))  ; and me\n", encoding="utf-8")
    os.chmod(path, 0o640)
    assert pug_cli("fmt", path).code == 0
    assert (
        path.read_text(encoding="utf-8") == "; keep me\n(concept (a ^id ?x)\n  :elements ((robot ^id ?x)))  ; and me\n"
    )
    assert (path.stat().st_mode & 0o777) == 0o640
    assert pug_cli("fmt", "--check", path).code == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["messy.pug"]  # no temporary file left


def test_fmt_refuses_files_with_errors(tmp_path, pug_cli):
    path = tmp_path / "bad.pug"
    path.write_text("(concept (a ^id ?x)\n", encoding="utf-8")
    ran = pug_cli("fmt", path)
    assert ran.code == 2
    assert "bad.pug:1:1: error: unbalanced '('" in ran.stderr
    assert "Traceback" not in ran.stderr
    assert path.read_text(encoding="utf-8") == "(concept (a ^id ?x)\n"


def test_write_atomic_leaves_the_old_file_when_writing_fails(tmp_path, monkeypatch):
    path = tmp_path / "kb.pug"
    path.write_text("old\n", encoding="utf-8")

    def fail(*_args):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError):
        write_atomic(path, "new\n")
    assert path.read_text(encoding="utf-8") == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["kb.pug"]


def test_write_atomic_creates_a_new_file_as_open_would(tmp_path):
    path = tmp_path / "new.pug"
    mask = os.umask(0o022)
    try:
        write_atomic(Path(path), '(include "x.pug")\n')
    finally:
        os.umask(mask)
    assert path.read_text(encoding="utf-8") == '(include "x.pug")\n'
    assert (path.stat().st_mode & 0o777) == 0o644
