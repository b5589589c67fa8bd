"""The semantic checker behind `pug check`: each rule, what it accepts, and how errors
are collected (all of them, each once, with positions)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from pug.check import Checker, check_files, check_kb
from pug.session import bundled
from pug.syntax.loader import load

BUNDLED = sorted([*bundled("kb").glob("*.pug"), *bundled("scenarios").glob("*.pug")])

ROVER_HEADER = """\
(control robot ^move-rate :max 0.1)
(control robot ^turn-rate :max 5.0)
"""


@pytest.fixture
def check(tmp_path, monkeypatch):
    """check(text, header=ROVER_HEADER) -> [(line, column, message)] for one file."""
    monkeypatch.chdir(tmp_path)

    def _check(text: str, header: str = "") -> list[tuple[int, int, str]]:
        (tmp_path / "t.pug").write_text(header + textwrap.dedent(text), encoding="utf-8")
        errors, _ = check_files(["t.pug"])
        return [(e.span.line, e.span.column, e.message) if e.span else (0, 0, e.message) for e in errors]

    return _check


def messages(found) -> list[str]:
    return [m for _, _, m in found]


@pytest.mark.parametrize("path", BUNDLED, ids=[f"{p.parent.name}/{p.name}" for p in BUNDLED])
def test_bundled_files_check_clean(path):
    errors, _ = check_files([str(path)])
    assert errors == [], "\n".join(e.render() for e in errors)


def test_bundled_files_check_clean_each_on_its_own_and_the_rover_files_together():
    assert check_files([str(p) for p in BUNDLED], each=True)[0] == []
    rover = [bundled(f) for f in ("kb/rover.pug", "kb/rover-skills.pug", "scenarios/approach.pug")]
    assert check_files([*rover, bundled("scenarios/avoid-obstacles.pug")])[0] == []


def test_files_named_together_are_one_knowledge_base_as_run_loads_them(check, tmp_path):
    """A skill in one file may use a concept of another (as `run S --kb K` allows), and a
    name both define is a duplicate, as `run` reports it; --each checks them apart."""
    (tmp_path / "k.pug").write_text(
        "(control robot ^move-rate :max 0.1)\n(concept (near ^id ?r) :elements ((robot ^id ?r ^x ?x)) :veracity 1.0)\n",
        encoding="utf-8",
    )
    (tmp_path / "s.pug").write_text(
        "(skill (go ?r) :elements ((robot ^id ?r)) :control ((robot ^id ?r ^move-rate +)) :target (near ^id ?r))\n",
        encoding="utf-8",
    )
    (tmp_path / "twin.pug").write_text("(concept (near ^id ?r) :elements ((robot ^id ?r)) :veracity 0.5)\n")
    assert check_files(["k.pug", "s.pug"])[0] == []
    alone = [e.message for e in check_files(["s.pug"])[0]]
    assert any("undefined predicate 'near'" in m for m in alone) and any("^move-rate" in m for m in alone)
    twice = check_files(["k.pug", "twin.pug"])[0]
    assert [(e.span.file, e.span.line, e.span.column) for e in twice] == [("twin.pug", 1, 1)]
    assert "duplicate concept 'near' (first defined at k.pug:2:1)" in twice[0].message
    assert check_files(["k.pug", "twin.pug"], each=True)[0] == []


def test_a_duplicate_across_files_checked_together_says_how_to_check_them_apart(pug_cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name in ("a.pug", "b.pug"):
        (tmp_path / name).write_text("(function f (?x) ?x)\n", encoding="utf-8")
    ran = pug_cli("check", "a.pug", "b.pug")
    assert ran.code == 2 and "b.pug:1:1: error: duplicate function 'f' (first defined at a.pug:1:1)" in ran.stderr
    assert ran.stderr.rstrip().endswith("--each checks each alone)")
    assert pug_cli("check", "--each", "a.pug", "b.pug").code == 0
    assert "--each" not in pug_cli("check", "a.pug").stderr


def test_the_cli_exits_0_on_clean_files(pug_cli):
    ran = pug_cli("check", "--each", *BUNDLED)
    assert ran.code == 0 and ran.stderr == ""


# ---------------------------------------------------------------- binding


def test_variables_bound_by_elements_conditions_and_earlier_binds(check):
    assert (
        check(
            """
        (concept (near ^id (?r ?o) ^gap ?g)
          :elements ((robot ^id ?r ^radius ?rr) (object ^id ?o ^distance ?d))
          :conditions ((facing ^id (?r ?o) ^angle ?a))
          :binds ((?g (- ?d ?rr)) (?h (* ?g ?a)))
          :veracity (cond ((< ?h 1.0) 1.0) (t 0.0)))
        (concept (facing ^id (?r ?o) ^angle ?a)
          :elements ((robot ^id ?r) (object ^id ?o ^angle ?a)))
        """
        )
        == []
    )


def test_a_bind_may_use_only_earlier_binds(check):
    found = check(
        """
        (concept (c ^id ?r)
          :elements ((robot ^id ?r))
          :binds ((?a (+ ?b 1)) (?b 2)))
        """
    )
    assert found == [(4, 18, "unbound variable ?b in :binds")]


def test_rebinding_a_variable_is_an_error(check):
    found = check("(concept (c ^id ?r) :elements ((robot ^id ?r ^d ?d)) :binds ((?d 1.0)))")
    assert messages(found) == ["?d is already bound; :binds must introduce a new variable"]


def test_a_negated_condition_binds_nothing(check):
    found = check(
        """
        (concept (near ^id (?r ?o)) :elements ((robot ^id ?r) (object ^id ?o)))
        (concept (alone ^id ?r)
          :elements ((robot ^id ?r))
          :conditions ((not (near ^id (?r ?o))))
          :veracity ?o)
        """
    )
    assert found == [(6, 13, "unbound variable ?o in :veracity")]


def test_a_motive_head_binds_its_variables(check):
    """Motives are matched against beliefs (rover.pug's collision motives use only the head)."""
    assert (
        check(
            """
        (concept (hit ^id (?r ?o) ^gap ?g) :elements ((robot ^id ?r) (object ^id ?o ^gap ?g)))
        (motive (hit ^id (?r ?o) ^gap ?g) :function (* -10.0 ?g) :type maintenance)
        """
        )
        == []
    )


def test_motive_conditions_may_match_percepts(check):
    """Table 1 (d): the motive's conditions are percept patterns."""
    assert (
        check(
            """
        (concept (robot-at ^id (?r ?o)) :elements ((robot ^id ?r) (object ^id ?o)))
        (motive (robot-at ^id (?r ?o))
          :conditions ((robot ^id ?r ^radius ?rr) (object ^id ?o ^type target ^distance ?d ^radius ?or))
          :function (cond ((< ?d (+ ?rr ?or 0.25)) 10.0) (t 0.0))
          :type achievement)
        """
        )
        == []
    )


def test_skill_and_process_head_arguments_are_not_binders(check):
    found = check(
        """
        (concept (at ^id ?r) :elements ((robot ^id ?r)))
        (skill (go ?r ?x) :elements ((robot ^id ?r)) :control ((robot ^id ?r ^move-rate +)) :target (at ^id ?r))
        (process (p ?r ?y) :elements ((robot ^id ?r ^move-rate ?m)) :changes ((robot ^id ?r ^x ?m)))
        """,
        ROVER_HEADER,
    )
    assert found == [
        (5, 15, "unbound variable ?x in the skill's head: head arguments must appear in :elements or :conditions"),
        (6, 16, "unbound variable ?y in the process's head: head arguments must appear in :elements or :conditions"),
    ]


def test_a_skill_targets_id_is_bound_by_the_goal(check):
    """A skill is retrieved for a goal and its target's ^id is matched against it."""
    assert (
        check(
            """
        (concept (at ^id ?r) :elements ((robot ^id ?r)))
        (skill (go ?r) :control ((robot ^id ?r ^move-rate +)) :target (at ^id ?r))
        """,
            ROVER_HEADER,
        )
        == []
    )


def test_function_bodies_use_only_their_parameters(check):
    found = check("(function f (?x ?y) (+ ?x ?z))")
    assert found == [(1, 27, "unbound variable ?z in function 'f': a body may use only its parameters")]


def test_unbound_variables_get_a_did_you_mean(check):
    found = check("(concept (c ^id ?robot) :elements ((robot ^id ?robot ^radius ?rr)) :veracity ?robt)")
    assert found[0][2] == "unbound variable ?robt in :veracity (did you mean '?robot'?)"


# ---------------------------------------------------------------- names


def test_conditions_name_concepts_or_entity_types(check):
    found = check(
        """
        (concept (near ^id (?r ?o)) :elements ((robot ^id ?r) (object ^id ?o)))
        (concept (c ^id (?r ?o))
          :conditions ((near ^id (?r ?o)) (robot ^id ?r) (marker ^id ?o) (nera ^id (?r ?o))))
        (scenario s :entities ((marker ^id M1)) :goals ((near ^id (R1 M1))))
        """
    )
    assert messages(found) == [
        "undefined predicate 'nera' in :conditions: no concept defines it and it is not an entity type "
        "(did you mean 'near'?)",
        "goal names 'R1', which no entity in :entities has",
    ]


def test_targets_and_goals_must_be_concepts(check):
    found = check(
        """
        (skill (go ?r) :elements ((robot ^id ?r)) :control ((robot ^id ?r ^move-rate +)) :target (robot ^id ?r))
        (scenario s :entities ((robot ^id R1)) :goals ((robot ^id R1)))
        """,
        ROVER_HEADER,
    )
    assert messages(found) == [
        "the :target must be a concept instance, but 'robot' is an entity type",
        "a scenario goal must be a concept instance, but 'robot' is an entity type",
    ]


def test_a_concept_may_not_take_an_entity_types_name(check):
    found = check(
        "(concept (robot ^id ?r) :conditions ((at ^id ?r)))\n(concept (at ^id ?r) :elements ((object ^id ?r)))",
        "(control robot ^move-rate :max 0.1)\n",
    )
    assert found == [(2, 10, "concept 'robot' has the name of an entity type (used as one at t.pug:1:1)")]


def test_unknown_functions_and_arity(check):
    found = check(
        """
        (function gap (?a ?b) (- ?a ?b))
        (concept (c ^id ?r)
          :elements ((robot ^id ?r ^d ?d))
          :veracity (+ (sqrt ?d ?d) (gap ?d) (-) (clamp ?d 0) (atan2 ?d ?d) (maxx ?d)))
        """
    )
    assert messages(found) == [
        "wrong number of arguments: 'sqrt' takes 1 argument, not 2",
        "wrong number of arguments: function 'gap' takes 2 arguments (?a ?b), not 1",
        "wrong number of arguments: '-' takes at least 1 argument, not 0",
        "wrong number of arguments: 'clamp' takes 3 arguments, not 2",
        "unknown function 'maxx' (did you mean 'max'?)",
    ]


def test_control_attributes_need_a_declaration(check):
    found = check(
        """
        (concept (at ^id ?r) :elements ((robot ^id ?r)))
        (skill (go ?r)
          :elements ((robot ^id ?r))
          :control ((robot ^id ?r ^move-rate +) (robot ^id ?r ^speed -) (rover ^id ?r ^move-rate +))
          :target (at ^id ?r))
        """,
        "(control robot ^move-rate :max 0.1)\n",
    )
    assert messages(found) == [
        "control attribute ^speed of 'robot' is not declared: it needs (control robot ^speed :max M)",
        "control attribute ^move-rate of 'rover' is not declared: it needs (control rover ^move-rate :max M) "
        "(did you mean 'robot ^move-rate'?)",
    ]


def test_a_control_may_be_a_numeric_expression_with_mismatch(check):
    """Table 1 (b): a PUG/U control function using the error signal $MISMATCH."""
    assert (
        check(
            """
        (concept (at ^id ?r) :elements ((robot ^id ?r)))
        (skill (go ?r)
          :elements ((robot ^id ?r))
          :control ((robot ^id ?r ^move-rate (* 0.5 $MISMATCH)))
          :target (at ^id ?r))
        """,
            ROVER_HEADER,
        )
        == []
    )


def test_mismatch_and_other_dollar_names_outside_control(check):
    found = check("(concept (c ^id ?r) :elements ((robot ^id ?r)) :veracity (+ $MISMATCH $ERR))")
    assert messages(found) == [
        "$MISMATCH (the error signal 1 - V of a skill's target) exists only in a skill's :control",
        "unknown architecture value '$ERR'; the only one is $MISMATCH",
    ]


def test_recursion_and_cycles(check):
    found = check(
        """
        (function f (?x) (g ?x))
        (function g (?x) (h ?x))
        (function h (?x) (f ?x))
        (function self (?x) (self ?x))
        (concept (a ^id ?r) :conditions ((b ^id ?r)))
        (concept (b ^id ?r) :conditions ((a ^id ?r)) :elements ((robot ^id ?r)))
        (concept (c ^id ?r) :conditions ((not (c ^id ?r))) :elements ((robot ^id ?r)))
        """
    )
    assert messages(found) == [
        "recursive function: f -> g -> h -> f (functions may not call themselves, directly or not)",
        "recursive function: self -> self (functions may not call themselves, directly or not)",
        "cyclic concept definition: a -> b -> a (a concept may not depend on itself through :conditions)",
        "cyclic concept definition: c -> c (a concept may not depend on itself through :conditions)",
    ]


def test_scenarios(check):
    found = check(
        """
        (concept (at ^id (?r ?o)) :elements ((robot ^id ?r) (object ^id ?o)))
        (scenario s
          :world rover-2d
          :entities ((robot ^id R1) (object ^id R1) (object ^x 1.0))
          :goals ((at ^id (R1 ?o)) (at)))
        """
    )
    assert messages(found) == [
        "unknown world 'rover-2d': :world is rover2d or process or gym (did you mean 'rover2d'?)",
        "two entities have ^id R1 (first at t.pug:5:14)",
        "an entity needs ^id, e.g. (robot ^id R1 ...)",
        "a scenario goal must be a concept instance with constant ids, not ?o",
        "a scenario goal needs ^id naming the entities it is about, e.g. (robot-at ^id (R1 O1))",
    ]


def test_a_function_may_not_take_a_primitives_name(check):
    assert messages(check("(function max (?x) ?x)\n(function cond (?x) ?x)")) == [
        "function 'max' has the name of a primitive; choose another name",
        "function 'cond' has the name of a primitive; choose another name",
    ]


def test_patterns_that_need_an_id(check):
    found = check(
        """
        (concept (at ^id ?r) :elements ((robot ^id ?r)))
        (skill (go ?r) :elements ((robot ^id ?r)) :control ((robot ^move-rate +) (robot ^id ?r)) :target (at ^x 1))
        (process (p ?r) :elements ((robot ^id ?r ^move-rate ?m)) :changes ((robot ^x ?m) (robt ^id ?r ^x ?m)))
        """,
        ROVER_HEADER,
    )
    assert messages(found) == [
        "a :control pattern needs ^id to say which entity it is about",
        "a :control pattern names no control attribute, e.g. (robot ^id ?r ^move-rate +)",
        "the :target needs ^id to say which entity it is about",
        "a :changes pattern needs ^id to say which entity it is about",
        "unknown entity type 'robt' in :changes (did you mean 'robot'?)",
    ]


# ---------------------------------------------------------------- collecting errors


def test_every_error_of_a_file_in_one_run_in_order(check):
    found = check(
        """
        (concept (a ^id ?r) :elements ((robot ^id ?r)) :veracity ?x)
        (concept (b ^id ?r) :elements ((robot ^id ?r)) :veracty 1.0)
        (concept (c ^id ?r) :elements ((robot ^id ?r ^v 1.2.3)))
        (concept (d ^id ?r) :conditions ((b ^id ?r) (c ^id ?r) (e ^id ?r)) :elements ((robot ^id ?r)))
        """
    )
    assert [(line, m.split(":")[0]) for line, _c, m in found] == [
        (2, "unbound variable ?x in "),
        (3, "unknown field '"),
        (4, "bad number '1.2.3'"),
        (5, "undefined predicate 'e' in "),
    ]  # b and c have errors of their own: they are not reported again where used


def test_a_missing_include_does_not_make_its_names_undefined(check):
    found = check('(include "gone.pug")\n(concept (a ^id ?r) :conditions ((from-gone ^id ?r)) :veracity (g ?r))')
    assert messages(found) == ["included file 'gone.pug' not found (looked for gone.pug)"]


def test_an_empty_file_is_an_error_but_a_file_of_includes_is_not(check, tmp_path):
    assert check("") == [(1, 1, "file holds no forms")]
    assert check("; nothing\n") == [(1, 1, "file holds no forms")]
    (tmp_path / "lib.pug").write_text("(control robot ^x :max 1.0)\n")
    assert check('(include "lib.pug")') == []


def test_errors_in_an_included_file_are_reported(check, tmp_path):
    (tmp_path / "lib.pug").write_text("(function f (?x) ?y)\n")
    found = check('(include "lib.pug")\n')
    assert found == [(1, 18, "unbound variable ?y in function 'f': a body may use only its parameters")]


def test_check_kb_on_a_loaded_knowledge_base(tmp_path):
    path = tmp_path / "k.pug"
    path.write_text("(concept (a ^id ?r) :elements ((robot ^id ?r)) :veracity (sqr ?r))\n")
    kb = load([path])
    (error,) = check_kb(kb)
    assert error.message == "unknown function 'sqr' (did you mean 'sqrt'?)"
    assert str(error.span) == f"{path}:1:59"
    assert [e.message for e in Checker(kb).run()] == [error.message]


def test_an_unbound_variable_is_reported_once_per_form(check):
    found = check(
        """
        (concept (at ^id ?r) :elements ((robot ^id ?r)))
        (skill (go ?r ?x)
          :elements ((robot ^id ?r))
          :binds ((?v (* ?x ?x)))
          :control ((robot ^id ?r ^move-rate (* ?v ?x)))
          :target (at ^id ?r))
        (function f (?a) (+ ?b ?b))
        """,
        ROVER_HEADER,
    )
    assert [(line, m.split(":")[0]) for line, _c, m in found] == [
        (5, "unbound variable ?x in the skill's head"),
        (10, "unbound variable ?b in function 'f'"),
    ]


def test_bundled_files_give_no_warnings():
    warnings: list = []
    check_files([str(p) for p in BUNDLED], warnings)
    assert warnings == [], "\n".join(w.render() for w in warnings)


def test_a_goal_judged_through_the_concepts_its_concept_needs(check):
    """The reason follows :conditions into the concept that cannot hold."""
    found = check(
        """
        (concept (seen ^id (?r ?o)) :elements ((robot ^id ?r) (object ^id ?o ^type target)))
        (concept (reached ^id (?r ?o)) :elements ((robot ^id ?r)) :conditions ((seen ^id (?r ?o))))
        (scenario s
          :entities ((robot ^id R1 ^x 1.0 ^y 1.0) (object ^id B1 ^type obstacle ^x 5.0 ^y 5.0))
          :goals ((reached ^id (R1 B1)) (not (reached ^id (R1 B1)))))
        """
    )
    assert found == [
        (
            6,
            11,
            "goal (reached ^id (R1 B1)) can have no belief in the initial state: reached needs (seen ^id (?r ?o)), "
            "and seen's element (object ^id ?o ^type target) matches no object: B1 has ^type obstacle, not target",
        )
    ]  # the negated goal can always hold


def test_numbers_never_make_a_goal_impossible(check):
    """Only what cannot change is judged: a far target is still reachable."""
    found = check(
        """
        (concept (near ^id (?r ?o)) :elements ((robot ^id ?r) (object ^id ?o ^distance ?d)) :veracity (< ?d 0.5))
        (scenario s
          :entities ((robot ^id R1 ^x 1.0 ^y 1.0) (object ^id T1 ^type target ^x 9.0 ^y 9.0))
          :goals ((near ^id (R1 T1))))
        """
    )
    assert found == []


def test_the_knowledge_base_has_a_table_for_every_form_that_has_one():
    from pug.memory import KnowledgeBase
    from pug.syntax.forms import FORMS, TABLES

    kb = KnowledgeBase()
    assert TABLES and all(hasattr(kb, t) for t in TABLES)
    assert {f.table for f in FORMS.values() if f.table} == set(TABLES)


def test_scope_says_which_binder_binds_each_variable():
    from pug import scope
    from pug.syntax.loader import parse_text

    (skill,) = parse_text(
        "(skill (s ?r ?o) :elements ((robot ^id ?r)) :conditions ((seen ^id (?r ?o) ^d ?d) (not (far ^id ?q)))"
        " :binds ((?u (* 2 ?d))) :control ((robot ^id ?r ^move-rate ?u)) :target (near ^id (?r ?o)))"
    ).forms
    assert scope.bound_by(skill) == {"r": ":elements", "o": ":target", "d": ":conditions", "u": ":binds"}


def test_family_entities_are_held_to_their_world(check):
    found = check(
        """
        (concept (at ^id (?r ?o)) :elements ((robot ^id ?r) (object ^id ?o ^type target)))
        (family f
          :draw ((?x (uniform 1.0 2.0)))
          :entities ((robot ^id R1 ^x ?x ^y 5.0 ^heding 0.0) (object ^id T ^type target ^x 8.0 ^y 5.0))
          :repeat ((2 (object ^id B ^type obstcle ^x (+ ?x 3.0)) :draw ()))
          :goals ((at ^id (R1 T))))
        """
    )
    assert messages(found) == [
        "unknown attribute ^heding of a robot in rover2d (did you mean ^heading?); "
        "a robot takes ^id, ^x, ^y, ^heading, ^radius, ^fuel",
        "object B has no ^y: an object in rover2d needs ^id, ^type, ^x and ^y",
        "object B: ^type must be target or obstacle, not 'obstcle' (did you mean 'obstacle'?)",
    ]


def test_a_veracity_or_motive_function_that_is_a_string_is_an_error(check):
    found = check(
        """
        (concept (hot ^id ?k) :elements ((kiln ^id ?k ^t ?t))
          :veracity (cond ((> ?t 5.0) 1.0) (t "cold")))
        (motive (hot ^id ?k) :function "hot" :type achievement)
        """
    )
    assert (3, 39, ":veracity is a string: it must be a numeric expression") in found
    assert (4, 32, "a motive's :function is a string: it must be a numeric expression") in found


def test_an_empty_goal_list_is_an_error_in_check_and_at_load(check, tmp_path, pug_cli):
    """With no goals a run would be 'achieved' before its first cycle (exit 0, nothing
    tested): the scenario (or family) is rejected at its empty :goals."""
    text = """\
        (include "pug:kb/rover.pug")
        (scenario bare :world rover2d
          :entities ((robot ^id R1 ^x 2.0 ^y 5.0 ^heading 0.0 ^radius 0.15 ^fuel 50.0))
          :goals ())
        (family none :world rover2d
          :entities ((robot ^id R1 ^x 2.0 ^y 5.0 ^heading 0.0 ^radius 0.15 ^fuel 50.0))
          :goals ())
        """
    assert check(text) == [
        (4, 10, "scenario :goals is empty: it needs at least one goal, e.g. ((robot-at ^id (R1 O1)))"),
        (7, 10, "family :goals is empty: it needs at least one goal, e.g. ((robot-at ^id (R1 O1)))"),
    ]
    ran = pug_cli("run", tmp_path / "t.pug", "--scenario", "bare")
    assert ran.code == 2 and ":4:10: error: scenario :goals is empty" in ran.stderr


def test_include_names_a_bundled_file_by_its_stable_name(check, tmp_path):
    scenario = """\
        (scenario mine :world rover2d
          :entities ((robot ^id R1 ^x 2.0 ^y 5.0 ^heading 0.0 ^radius 0.15 ^fuel 50.0)
                     (object ^id O1 ^type target ^x 5.0 ^y 5.0 ^radius 0.4))
          :goals ((robot-at ^id (R1 O1))))
        """
    assert check('(include "pug:kb/rover.pug")\n' + scenario) == []
    # the same file reached by its path and by its name is loaded once: no duplicates
    assert check(f'(include "pug:kb/rover.pug")\n(include "{bundled("kb/rover.pug")}")\n' + scenario) == []
    found = check('(include "pug:kb/rovers.pug")\n(include "pug:kbs/rover.pug")\n' + scenario)
    assert [(line, col) for line, col, _ in found] == [(1, 1), (2, 1)]
    assert found[0][2].startswith("included file 'pug:kb/rovers.pug' not found")
    assert found[1][2].startswith("include 'pug:kbs/rover.pug': not a shipped folder: 'kbs'")


def test_stable_names_of_bundled_files_and_of_written_includes(tmp_path):
    from pug.resources import include_path, resolve, stable_name

    rover = bundled("kb/rover.pug")
    assert stable_name(rover) == "pug:kb/rover.pug"
    assert stable_name(bundled("scenarios/families/approach.pug")) == "pug:scenarios/families/approach.pug"
    assert stable_name(tmp_path / "mine.pug") is None
    assert include_path(rover, tmp_path) == "pug:kb/rover.pug"
    (tmp_path / "lab" / "out").mkdir(parents=True)
    assert include_path(tmp_path / "lab" / "mine.pug", tmp_path / "lab" / "out") == "../mine.pug"
    far = tmp_path / "a" / "b" / "c" / "d"
    assert include_path(tmp_path / "x.pug", far) == str((tmp_path / "x.pug").resolve())
    assert Path(resolve("pug:kb/rover-skills.pug", "kb")) == bundled("kb/rover-skills.pug")
