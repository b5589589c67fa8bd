"""The reader (text -> S-expressions with spans and comments), the builder (-> AST) and
the loader (includes, cycles, duplicates)."""

from __future__ import annotations

import textwrap

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pug.errors import PugError, PugErrors, Span
from pug.syntax import ast
from pug.syntax.loader import Loader, build_text, load, parse_file, parse_text
from pug.syntax.reader import decode, parser, read, read_all
from pug.syntax.sexpr import Atom, SList


def atoms(items):
    out = []
    for i in items:
        if isinstance(i, Atom):
            out.append((i.kind, i.text))
        else:
            out.extend(atoms(i.items))
    return out


def dump(items):
    """Everything the reader produced, positions included (spans are not in ==)."""
    out = []

    def walk(node):
        out.append((type(node).__name__, getattr(node, "kind", None), getattr(node, "text", None), node.span))
        for child in getattr(node, "items", ()):
            walk(child)

    for item in items:
        walk(item)
    return out


# ---------------------------------------------------------------- the grammar


def test_the_grammar_is_lalr_and_strict():
    assert parser().options.parser == "lalr"
    assert parser().options.strict


def test_the_reader_is_lark_with_an_inline_transformer():
    """No parse tree is built: the parser's result is already the S-expression models."""
    assert parser().options.transformer is not None
    items, _ = read("(a (b 1))")
    assert isinstance(items[0], SList)


# ---------------------------------------------------------------- tokens and spans


def test_atoms_of_every_kind():
    items, _ = read('(robot-at ^id (?r ?o) :max 0.1 -2 3e5 .5 +4 "a b" *dd <= + - $MISMATCH)')
    assert atoms(items) == [
        ("symbol", "robot-at"),
        ("attribute", "^id"),
        ("variable", "?r"),
        ("variable", "?o"),
        ("keyword", ":max"),
        ("number", "0.1"),
        ("number", "-2"),
        ("number", "3e5"),
        ("number", ".5"),
        ("number", "+4"),
        ("string", '"a b"'),
        ("symbol", "*dd"),
        ("symbol", "<="),
        ("symbol", "+"),
        ("symbol", "-"),
        ("symbol", "$MISMATCH"),
    ]


def test_spans_are_exact_and_ends_exclusive():
    (form,), _ = read("(a ?b\n  (c))", "f.pug")
    assert form.span == Span("f.pug", 1, 1, 2, 7)
    a, b, inner = form.items
    assert a.span == Span("f.pug", 1, 2, 1, 3)
    assert b.span == Span("f.pug", 1, 4, 1, 6)
    assert inner.span == Span("f.pug", 2, 3, 2, 6)
    assert inner.items[0].span == Span("f.pug", 2, 4, 2, 5)


def test_comments_are_kept_with_positions():
    _, comments = read("; one\n(a) ; two\r\n  ;; three\n")
    assert [(c.line, c.column, c.text) for c in comments] == [(1, 1, "; one"), (2, 5, "; two"), (3, 3, ";; three")]


def test_spans_are_not_part_of_equality():
    assert read("(a b)")[0] == read("\n\n   (a\n b)")[0]
    assert parse_text("(control robot ^x :max 1.0)").forms == parse_text("\n(control  robot ^x\n :max 1.0)").forms


_PIECES = st.sampled_from(
    ["(", ")", " ", "\n", "\t", "a", "robot-at", "?x", "^id", ":max", "1", "-2.5", "3e-2", ".5", "+", "-", "*dd",
     "<=", '"s"', '"a\\"b"', "; c\n", "$M", "x:y", "1.2.3", "?", "^", ":", "4x", '"open', "\u00a0", "-.5", "+a"]
)  # fmt: skip


def _text_of(node) -> str:
    if isinstance(node, Atom):
        return node.text
    return "(" + " ".join(_text_of(i) for i in node.items) + ")"


def _slice(text: str, span: Span) -> str:
    lines = text.split("\n")
    if span.line == span.end_line:
        return lines[span.line - 1][span.column - 1 : span.end_column - 1]
    parts = [lines[span.line - 1][span.column - 1 :], *lines[span.line : span.end_line - 1]]
    return "\n".join([*parts, lines[span.end_line - 1][: span.end_column - 1]])


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(_PIECES, max_size=30).map("".join))
def test_reading_any_text_gives_spans_that_cover_exactly_their_text_or_positioned_errors(text):
    result = read_all(text, "t.pug")
    rows = text.split("\n")
    for error in result.errors:  # never a crash; every error points into the text
        assert 1 <= error.span.line <= len(rows)
        assert 1 <= error.span.column <= len(rows[error.span.line - 1]) + 1
    for node, _ in _walk(result.items):
        if isinstance(node, Atom):
            assert _slice(text, node.span) == node.text
        else:
            assert _slice(text, node.span)[0] == "(" and _slice(text, node.span)[-1] == ")"
    for comment in result.comments:
        assert rows[comment.line - 1][comment.column - 1 :].rstrip() == comment.text
    if not result.errors:  # what was read, written out again, reads back the same
        again = read(" ".join(_text_of(i) for i in result.items))[0]
        assert again == result.items


def _walk(items):
    for item in items:
        yield item, None
        if isinstance(item, SList):
            yield from _walk(item.items)


# ---------------------------------------------------------------- syntax errors


@pytest.mark.parametrize(
    ("text", "where", "message"),
    [
        ("(a\n  (b)", (1, 1), "unbalanced '('"),
        ("(a))", (1, 4), "unbalanced ')'"),
        ("(a 1.2.3)", (1, 4), "bad number '1.2.3'"),
        ("(a 4x)", (1, 4), "bad number '4x'"),
        ('(a "b)', (1, 4), "unterminated string"),
        ("(a ? b)", (1, 4), "'?' must be followed by a name"),
        ("(a ^ b)", (1, 4), "'^' must be followed by a name"),
        ("(a : b)", (1, 4), "':' must be followed by a name"),
        ("(a \u00a0b)", (1, 4), "unexpected character U+00A0"),
        ("(a\x0bb)", (1, 3), "unexpected character U+000B"),
    ],
)
def test_syntax_errors_are_positioned(text, where, message):
    with pytest.raises(PugError) as info:
        read(text, "f.pug")
    assert (info.value.span.line, info.value.span.column) == where
    assert message in info.value.message


def test_reading_recovers_at_top_level_forms():
    text = "(a 1.2.3)\n(b)\n(c ?)\n)\n(d (e)\n(concept f)\n(h)"
    result = read_all(text, "f.pug")
    assert [(e.span.line, e.span.column) for e in result.errors] == [(1, 4), (3, 4), (4, 1), (5, 1)]
    assert [e.message for e in result.errors][2:] == [
        "unbalanced ')': no '(' to close",
        "unbalanced '(': this list is never closed",
    ]
    assert [i.items[0].text for i in result.items] == ["b", "concept", "h"]
    assert [d.items[0].text for d in result.dropped] == ["a", "c", "d"]


def test_a_form_keyword_at_column_one_starts_a_new_form_only_after_an_unclosed_list():
    # valid text: a form keyword at column 1 inside a list is just a symbol
    items, _ = read("(a\n(concept b))")
    assert len(items) == 1
    result = read_all("(concept (a ^id ?x)\n  :elements ((robot ^id ?x))\n(skill (s))\n")
    assert [(e.span.line, e.span.column, e.message) for e in result.errors] == [
        (1, 1, "unbalanced '(': this list is never closed")
    ]
    assert [i.items[0].text for i in result.items] == ["skill"]


def test_dropped_forms_are_remembered_by_name():
    result = build_text("(concept (a ^id ?x) :elements ((r ^v 1.2.3)))\n(skill (s ?x) :nope 1)\n", "f.pug")
    assert result.broken == {("concept", "a"), ("skill", "s")}
    assert [e.span.line for e in result.errors] == [1, 2, 2, 2]  # bad number; :control, :target, :nope


def test_decode_rejects_binary_and_non_utf8_with_positions():
    with pytest.raises(PugError) as info:
        decode(b"(a)\n(b\x00)", "f.pug")
    assert (info.value.span.line, info.value.span.column) == (2, 3)
    assert "binary" in info.value.message
    with pytest.raises(PugError) as info:
        decode("(é ".encode() + b"\xff)", "f.pug")
    assert (info.value.span.line, info.value.span.column) == (1, 4)
    assert decode(b"\xef\xbb\xbf(a)", "f.pug") == "(a)"  # a byte-order mark is dropped


# ---------------------------------------------------------------- the builder

TABLES = """\
(concept (robot-at ^id (?r ?o) ^distance ?d)
  :elements ((robot ^id ?r ^radius ?rr) (object ^id ?o ^distance ?d ^radius ?or))
  :binds ((?b (- ?d (+ ?rr ?or))))
  :veracity (cond ((> ?b 10.0) 0.0) ((= ?b 0.0) 1.0) (t (/ (- 10.0 ?b) 10.0))))

(skill (move-to ?r ?o)
  :elements ((robot ^id ?r) (object ^id ?o))
  :conditions ((robot-oblique ^id (?r ?o)))
  :control ((robot ^id ?r ^move-rate (* 0.5 $MISMATCH)))
  :target ((robot-at ^id (?r ?o))))

(process (move-wrt-object ?r ?o)
  :elements ((robot ^id ?r ^move-rate ?m) (object ^id ?o ^distance ?d ^angle ?a))
  :changes ((object ^id ?o ^distance (*dd ?d ?a ?m) ^angle (*da ?d ?a ?m))))

(motive (robot-at ^id (?r ?o))
  :conditions ((robot ^id ?r ^radius ?rr) (object ^id ?o ^type target ^distance ?d ^radius ?or))
  :function (cond ((< ?d (+ ?rr ?or 0.25)) 10.0) (t 0.0))
  :type achievement)

(skill (turn-right-to ?r ?o)
  :elements ((robot ^id ?r) (object ^id ?o))
  :conditions ((robot-left-of ^id (?r ?o)))
  :control ((robot ^id ?r ^turn-rate +))
  :target (affords-move-to ^id (?r ?o)))

(concept (affords-move-to ^id (?r ?o))
  :elements ((robot ^id ?r ^move-rate ?m) (object ^id ?o ^distance ?d ^angle ?a))
  :binds ((?u (+ (*dd ?d ?a ?m))))
  :veracity (cond ((< ?u 0.0) 0) ((= ?u ?m) 1.0) (t (/ (- ?m ?u) ?m))))
"""


def test_the_papers_tables_build():
    """Tables 1 and 2 of the paper, as printed there (Table 1 (b) wraps its target in a
    list; the builder accepts that)."""
    module = parse_text(TABLES, "tables.pug")
    concept, skill, process, motive, _turn, affords = module.forms
    assert concept.head == ast.Pattern(
        "robot-at", (ast.Slot("id", ast.Tuple((ast.Var("r"), ast.Var("o")))), ast.Slot("distance", ast.Var("d")))
    )
    assert skill.target == ast.Pattern("robot-at", (ast.Slot("id", ast.Tuple((ast.Var("r"), ast.Var("o")))),))
    assert skill.control[0].get("move-rate") == ast.Call("*", (ast.Num(0.5), ast.Sym("$MISMATCH")))
    assert process.changes[0].get("distance") == ast.Call("*dd", (ast.Var("d"), ast.Var("a"), ast.Var("m")))
    assert motive.type == "achievement"
    assert isinstance(affords.veracity, ast.Cond) and affords.veracity.clauses[0].value == ast.Num(0)


def test_numbers_keep_int_or_float():
    body = parse_text("(function f () (+ 1 1.0 -2 2e3 .5))").forms[0].body
    assert [type(a.value) for a in body.args] == [int, float, int, float, float]


def test_strings_unescape():
    body = parse_text(r'(function f () (g "a\"b" "c\\d" "e\nf" "tab\t"))').forms[0].body
    assert [a.value for a in body.args] == ['a"b', "c\\d", "e\nf", "tab\t"]


def test_builder_errors_name_the_place():
    text = textwrap.dedent("""\
        (concept (a ^id ?x)
          :elements ((robot ^id ?x))
          :veracty 1.0)
        (skill (s ?x) :elements ((robot ^id ?x)) :control ((robot ^id ?x ^v +)))
        (motive (a ^id ?x) :function 1 :type sometimes)
        (scenario z :entities ((robot ^id R1 ^x ?v)) :goals ((g ^id R1)))
        """)
    with pytest.raises(PugErrors) as info:
        parse_text(text, "f.pug")
    found = [(e.span.line, e.span.column, e.message) for e in info.value.errors]
    assert found == [
        (3, 3, "unknown field ':veracty' in concept (did you mean ':veracity'?)"),
        (4, 2, "skill is missing its required field ':target'"),
        (5, 38, "motive :type must be achievement or maintenance, not 'sometimes'"),
        (6, 38, "entity attribute ^x must be a constant: a number, a symbol, a string or a tuple of them"),
    ]


def test_scenario_records_where_its_world_is_written():
    (scenario,) = parse_text("(scenario s\n  :world process :entities () :goals ((g ^id A)))", "f.pug").forms
    assert scenario.world == "process"
    assert scenario.world_span == Span("f.pug", 2, 10, 2, 17)


# ---------------------------------------------------------------- the loader


def test_includes_are_relative_to_the_including_file(tmp_path):
    (tmp_path / "kb").mkdir()
    (tmp_path / "kb" / "base.pug").write_text("(control robot ^move-rate :max 0.1)\n")
    (tmp_path / "kb" / "mid.pug").write_text('(include "base.pug")\n(concept (c ^id ?r) :elements ((robot ^id ?r)))\n')
    (tmp_path / "top.pug").write_text('(include "kb/mid.pug")\n')
    kb = load([tmp_path / "top.pug"])
    assert set(kb.concepts) == {"c"}
    assert kb.control_max("robot", "move-rate") == 0.1
    assert len(kb.files) == 3


def test_an_include_cycle_names_the_chain(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.pug").write_text('(include "b.pug")\n')
    (tmp_path / "b.pug").write_text('\n(include "a.pug")\n')
    with pytest.raises(PugErrors) as info:
        load(["a.pug"])
    (error,) = info.value.errors
    assert (error.span.file, error.span.line, error.span.column) == ("b.pug", 2, 1)
    assert error.message == "include cycle: a.pug -> b.pug -> a.pug"


def test_a_missing_include_is_an_error_at_the_include(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.pug").write_text('(concept (c ^id ?r) :elements ((robot ^id ?r)))\n(include "gone.pug")\n')
    loader = Loader()
    loader.load("a.pug")
    (error,) = loader.errors
    assert (error.span.line, error.span.column) == (2, 1)
    assert "included file 'gone.pug' not found" in error.message
    assert loader.incomplete
    assert "c" in loader.kb.concepts  # the rest of the file still loads


def test_duplicates_name_both_places(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "lib.pug").write_text("(function f (?x) ?x)\n")
    (tmp_path / "a.pug").write_text('(include "lib.pug")\n\n(function f (?y) ?y)\n')
    with pytest.raises(PugErrors) as info:
        load(["a.pug"])
    (error,) = info.value.errors
    assert str(error.span) == "a.pug:3:1"
    assert error.message == "duplicate function 'f' (first defined at lib.pug:1:1)"


def test_knowledge_files_follow_includes_and_keep_one_file_domains(tmp_path, monkeypatch):
    """Every file that defines knowledge, named or reached through includes, scenario or
    not; a file holding only includes and scenarios is none."""
    monkeypatch.chdir(tmp_path)
    scenario = "(scenario {} :world process :entities () :goals ((g ^id A)))\n"
    (tmp_path / "base.pug").write_text("(function f (?x) ?x)\n")
    (tmp_path / "domain.pug").write_text('(include "base.pug")\n(function g (?x) ?x)\n' + scenario.format("d"))
    (tmp_path / "mine.pug").write_text('(include "domain.pug")\n' + scenario.format("m"))
    loader = Loader()
    loader.load("mine.pug")
    assert not loader.errors
    assert loader.kb.knowledge_files == ["domain.pug", "base.pug"]


def test_a_file_with_an_error_still_loads_its_other_forms(tmp_path):
    path = tmp_path / "a.pug"
    path.write_text("(concept (a ^id ?x) :elements ((robot ^id ?x)))\n(concept (b ^id ?x) :nope 1)\n")
    loader = Loader()
    loader.load(path)
    assert list(loader.kb.concepts) == ["a"]
    assert loader.broken == {("concept", "b")}
    with pytest.raises(PugErrors):
        parse_file(path)


def test_an_unreadable_file_is_reported_at_its_start(tmp_path):
    with pytest.raises(PugErrors) as info:
        parse_file(tmp_path / "none.pug", "none.pug")
    (error,) = info.value.errors
    assert str(error.span) == "none.pug:1:1"
    assert "cannot read file" in error.message


def test_big_files_read_without_leaving_the_collector_off(tmp_path):
    import gc

    text = "(concept (c ^id ?r) :elements ((robot ^id ?r)))\n" * 5000
    assert len(text) > 200_000
    result = build_text(text, "big.pug")
    assert not result.errors and len(result.module.forms) == 5000
    assert gc.isenabled()


def test_lists_hold_exactly_what_was_read():
    (form,), _ = read("(a () (b))")
    assert form == SList((Atom("symbol", "a"), SList(()), SList((Atom("symbol", "b"),))))


def test_the_language_reference_covers_every_form_field_and_primitive():
    from pathlib import Path

    from pug.expr import PRIMITIVES
    from pug.syntax.forms import FORM_KEYWORDS, FORMS

    doc = (Path(__file__).parent.parent / "docs" / "language.md").read_text(encoding="utf-8")
    for keyword in FORM_KEYWORDS:
        assert f"### `{keyword}`" in doc, keyword
    for form in FORMS.values():
        for name in form.allowed:
            assert f"`{name}`" in doc, name
    for name in PRIMITIVES:
        assert f"`{name}`" in doc, name


_FORMS = st.lists(
    st.sampled_from(
        [
            "(control robot ^move-rate :max 0.1)",
            "(concept (near ^id (?r ?o))\n  :elements ((robot ^id ?r) (object ^id ?o ^distance ?d)))",
            '(include "rover.pug")',
            "(function f (?x) (* 2.0 ?x))",
            "(skill (go ?r)\n  :elements ((robot ^id ?r))\n  :control ((robot ^id ?r ^move-rate +))\n  :target (near ^id ?r))",
        ]
    ),
    min_size=2,
    max_size=6,
)
_BREAKS = st.sampled_from([" 1.2.3", " ?", ' "open', " \u00a0", " (", " ^"])


@settings(max_examples=150, deadline=None)
@given(_FORMS, st.data())
def test_one_broken_form_never_hides_the_others(forms, data):
    """Recovery at top-level forms: break one form (a bad token, or a list left open
    with the next form starting at column 1) and every other form still reads, intact."""
    k = data.draw(st.integers(0, len(forms) - 1))
    bad = data.draw(_BREAKS)
    broken = forms[k][:-1] + bad + forms[k][-1]  # inside its last list
    text = "\n".join([*forms[:k], broken, *forms[k + 1 :]]) + "\n"
    result = read_all(text, "f.pug")
    assert result.errors
    assert (result.errors[0].span.line, 1) >= (1 + sum(f.count("\n") + 1 for f in forms[:k]), 1)
    expected = [read(f)[0][0] for i, f in enumerate(forms) if i != k]
    assert list(result.items) == expected
    assert len(result.dropped) == 1


def test_a_fault_inside_a_learned_form_names_the_form_and_its_goal():
    """Learned forms have no file; the knowledge base positions each in its own printed
    text, so a runtime fault points into it and names what was learned, for which goal."""
    import dataclasses

    from pug.expr import FunctionLibrary, compile_expr
    from pug.memory import KnowledgeBase

    (concept,) = parse_text("(concept (c ^id ?r) :elements ((robot ^id ?r ^d ?d)) :veracity (/ 1.0 ?d))").forms
    concept = dataclasses.replace(concept, span=None, comment="learned by pug: scenario s, cycle 3, goal (g ^id R1)")
    kb = KnowledgeBase()
    stored = kb.learn(concept)
    assert stored == concept and kb.concepts["c"] is stored and stored.comment == concept.comment
    with pytest.raises(PugError) as info:
        compile_expr(stored.veracity, FunctionLibrary({}))({"d": 0.0, "r": "R1"})
    shown = info.value.render(kb.sources)
    assert shown.startswith("learned concept c (scenario s, cycle 3, goal (g ^id R1)):4:13: error: division by zero")
    assert "  :veracity (/ 1.0 ?d))" in shown


# ---------------------------------------------------------------- learned forms' positions


def _with_spans(node):
    if isinstance(node, Atom):
        return [(node.kind, node.text, node.span)]
    return [("list", None, node.span), *(x for item in node.items for x in _with_spans(item))]


def _all_forms():
    from pug.session import bundled, make_session

    kb = load([str(bundled("scenarios/avoid-obstacles.pug")), str(bundled("kb/rover-skills.pug"))])
    session = make_session(bundled("scenarios/avoid-obstacles.pug"), learn=True)
    session.agent.run()
    learned = [f for f in session.agent.kb.learned]
    cart = load([str(bundled("scenarios/cart.pug"))])
    return [*kb.concepts.values(), *kb.skills.values(), *kb.functions.values(), *cart.processes.values(), *learned]


def test_a_printed_form_carries_exactly_the_positions_reading_its_text_gives():
    """The learner's forms are positioned in their printed text without a reparse: the
    spans the printer records are the reader's, node for node (comments included)."""
    from pug.syntax.printer import positioned, print_form

    forms = _all_forms()
    assert any(getattr(f, "comment", None) for f in forms)  # provenance comments shift the lines
    for form in forms:
        text, sexpr = positioned(form, "learned")
        assert text == print_form(form)
        [again], _comments = read(text, "learned")
        assert _with_spans(sexpr) == _with_spans(again)
