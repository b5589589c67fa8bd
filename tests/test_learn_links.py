"""Issue 9, cases 5 and 6 at the level of the learner's stages: links carried by a third
entity (a wall whose ^between and ^and name the two rooms it couples) are kept in the
learned skill and affordance, whatever the order of :elements; and the executed step
of a target with :conditions is predicted with the belief's veracity."""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import pytest

from pug.beliefs import Inference
from pug.learn import Learner
from pug.state import Goal
from pug.syntax import ast
from pug.syntax.loader import load
from pug.syntax.printer import print_form

WALL_PARTS = ["(wall ^id ?w ^between ?a ^and ?b)", "(room ^id ?a ^temperature ?ca)", "(room ^id ?b ^temperature ?cb)"]
ROOMS = """
(control heater ^power :max 1.0)
(concept (room-warm ^id ?r)
  :elements ((room ^id ?r ^temperature ?c))
  :veracity (cond ((>= ?c 20.0) 1.0) ((<= ?c 10.0) 0.0) (t (/ (- ?c 10.0) 10.0))))
(process (heating ?h ?r)
  :elements ((heater ^id ?h ^power ?p ^room ?r) (room ^id ?r ^temperature ?c))
  :changes ((room ^id ?r ^temperature (* 1.0 ?p))))
(process (through-the-wall ?a ?b)
  :elements ({wall})
  :changes ((room ^id ?a ^temperature (* -0.02 (- ?ca ?cb)))
            (room ^id ?b ^temperature (* 0.02 (- ?ca ?cb)))))
"""
PERCEPTS = {
    "heater": [{"id": "H1", "room": "K2", "power": 0.0}, {"id": "H2", "room": "K1", "power": 0.0}],
    "room": [{"id": "K1", "temperature": 11.0}, {"id": "K2", "temperature": 16.0}],
    "wall": [{"id": "W1", "between": "K2", "and": "K1"}],
}


def kb_of(tmp_path: Path, text: str):
    path = tmp_path / "k.pug"
    path.write_text(text, encoding="utf-8")
    return load([path])


def learn(kb, goal: Goal, percepts: dict) -> list:
    learner = Learner(kb)
    state = Inference(kb).infer(percepts)
    assert learner.learn(goal, state, frozenset(), "task-planning", 0)
    return [f for f in kb.learned if isinstance(f, ast.Skill)]


def wall_of(skill: ast.Skill) -> tuple[str, str]:
    """Which slot of the skill's wall names the target's room, and which the other."""
    [wall] = [p for p in skill.elements if p.type == "wall"]
    room = skill.target.get("id")
    return tuple(sorted(s.attr for s in wall.slots if s.attr != "id" and s.value == room))


@pytest.mark.parametrize("order", list(itertools.permutations(WALL_PARTS)))
def test_a_wall_between_two_rooms_is_kept_in_either_direction(tmp_path, order):
    """K1 is the wall's ^and, K2 its ^between: each goal gets a skill whose elements keep
    the wall with the link that makes it one of that room's walls, in any order of the
    wall process's :elements, and the second goal is not blocked by the first skill."""
    kb = kb_of(tmp_path, ROOMS.format(wall=" ".join(order)))
    learner = Learner(kb)
    for goal in (Goal("room-warm", "K1"), Goal("room-warm", "K2")):
        assert learner.learn(goal, Inference(kb).infer(PERCEPTS), frozenset(), "task-planning", 0)
    first, second = (f for f in kb.learned if isinstance(f, ast.Skill))
    assert wall_of(first) == ("and",) and wall_of(second) == ("between",)
    for skill in (first, second):
        concept = kb.concepts[skill.conditions[0].type]
        assert any(p.type == "wall" for p in concept.elements)
        # the wall's term in the affordance reads the *other* room's temperature
        [other] = [p for p in concept.elements if p.type == "room" and p.get("id") != skill.target.get("id")]
        assert other.get("temperature") is not None


def _shape(kb) -> list[str]:
    """Learned forms up to variable names."""
    return [re.sub(r"\?[\w-]+", "?", print_form(f)) for f in kb.learned]


def test_the_order_of_the_wall_process_elements_never_changes_the_forms(tmp_path):
    shapes = []
    for k, order in enumerate(itertools.permutations(WALL_PARTS)):
        folder = tmp_path / str(k)
        folder.mkdir()
        kb = kb_of(folder, ROOMS.format(wall=" ".join(order)))
        learn(kb, Goal("room-warm", "K1"), PERCEPTS)
        shapes.append(sorted(_shape(kb)))
    assert all(s == shapes[0] for s in shapes)


# ---------------------------------------------------------------- case 6: conditions

SOUP = """
(control shaker ^shake :max 1.0)
(concept (soup-hot ^id ?s)
  :elements ((pot ^id ?s ^temperature ?c))
  :veracity (cond ((>= ?c 90.0) 1.0) ((<= ?c 20.0) 0.0) (t (/ (- ?c 20.0) 70.0))))
(concept (covered ^id ?s) :elements ((pot ^id ?s ^lid on)))
(concept (kitchen-warm ^id ?k)
  :elements ((kitchen ^id ?k) (thermometer ^id ?m ^room ?k ^reading ?t))
  :veracity (/ ?t 20.0))
(concept (soup-ready ^id ?s)
  :elements ((pot ^id ?s ^salt ?x) (kitchen ^id ?k))
  :conditions ((soup-hot ^id ?s) (covered ^id ?s) (kitchen-warm ^id ?k))
  :veracity (cond ((>= (abs (- ?x 5.0)) 2.0) 0.0) (t (- 1.0 (/ (abs (- ?x 5.0)) 2.0)))))
(process (salting ?k ?s)
  :elements ((shaker ^id ?k ^shake ?u) (pot ^id ?s ^salt ?x))
  :changes ((pot ^id ?s ^salt (* 0.8 ?u))))
"""
SOUP_STATE = {
    "shaker": [{"id": "K1", "shake": 0.0}],
    "pot": [{"id": "P1", "salt": 4.7, "temperature": 20.0, "lid": "on"}],
    "kitchen": [{"id": "R1"}],
    "thermometer": [{"id": "M1", "room": "R1", "reading": 20.0}],
}


def test_the_executed_step_reads_the_conditions_veracities(tmp_path):
    """The shaker runs at 0.8 x (1 - V) with V the belief's veracity, the least of the
    salt's own veracity and the conditions'. The affordance predicts that step: the
    soup's heat is read (the pot gains ^temperature), the lid (a percept pattern, no
    veracity) adds nothing, nor does the kitchen's warmth, read from a thermometer
    that is not one of the target's elements (it would need a join of its own)."""
    from pug.learn.target import analyse_target

    kb = kb_of(tmp_path, SOUP)
    target = analyse_target(kb, Goal("soup-ready", "P1"))
    [pot] = [p for p in target.elements if p.type == "pot"]
    assert isinstance(pot.get("temperature"), ast.Var)
    assert target.veracity.op == "min"
    assert [a.op for a in target.veracity.args] == ["*soup-ready-v", "*soup-hot-v"]
    assert "*soup-hot-v" in {f.name for f in target.functions}


def test_a_cold_soup_near_the_peak_affords_no_full_shake(tmp_path):
    """Cold soup: V = 0, so the shaker would run at full effect, 4.7 -> 5.5, farther from
    the peak at 5: the affordance is 0. Hot soup: V is the salt's own 0.85, the step
    0.12, which helps."""
    kb = kb_of(tmp_path, SOUP)
    [skill] = learn(kb, Goal("soup-ready", "P1"), {**SOUP_STATE, "pot": [{**SOUP_STATE["pot"][0], "salt": 1.0}]})
    inference = Inference(kb)
    affords = skill.conditions[0].type
    for temperature, expected in ((20.0, 0.0), (90.0, 1.0)):
        state = inference.infer({**SOUP_STATE, "pot": [{**SOUP_STATE["pot"][0], "temperature": temperature}]})
        [belief] = state.beliefs[affords].values()
        assert (belief.veracity > 0.0) == (expected > 0.0), (temperature, belief.veracity)


ROW = {
    "heater": [{"id": f"H{k}", "room": f"K{k}", "power": 0.0} for k in (1, 2, 3)],
    "room": [{"id": "K1", "temperature": 11.0}, {"id": "K2", "temperature": 16.0}, {"id": "K3", "temperature": 13.0}],
    "wall": [{"id": "W1", "between": "K1", "and": "K2"}, {"id": "W2", "between": "K2", "and": "K3"}],
}


def _negations(skill: ast.Skill) -> list[tuple]:
    """The percept patterns a skill's :conditions negate, as (type, (attr, value) ...)."""
    return sorted(
        (c.pattern.type, *((s.attr, s.value.name) for s in c.pattern.slots))
        for c in skill.conditions
        if isinstance(c, ast.Not)
    )


def test_a_skill_learned_at_an_end_of_a_row_does_not_apply_in_the_middle(tmp_path):
    """K1 is only a wall's ^between: the wall at its ^and is a drift alternative the
    state lacks, so the skill sums no term for it and must not apply to K2, which is
    both (docs/learning.md, case 5: a skill applies only where its structure is exact)."""
    from pug.state import StateProcessor

    kb = kb_of(tmp_path, ROOMS.format(wall=WALL_PARTS[0] + " " + " ".join(WALL_PARTS[1:])))
    [end] = learn(kb, Goal("room-warm", "K1"), ROW)
    assert _negations(end) == [("wall", ("and", "r"))]
    middle = learn(kb, Goal("room-warm", "K2"), ROW)[-1]
    assert _negations(middle) == []  # both walls are in its elements: exact as it is
    inference = Inference(kb)
    state = inference.infer(ROW)
    cskill = StateProcessor(kb, inference).skills[end.name]
    by_room = {i.target.id: cskill.affordance(i, state) for i in cskill.instances(state)}
    assert by_room["K1"] > 0.0 and by_room["K2"] == 0.0
