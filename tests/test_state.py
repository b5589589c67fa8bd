"""State processing and the beliefs it reads: the control rule S x M x (1 - V), sums and
clamping, PUG/U numeric controls with $MISMATCH, the §3.3 principles of parallel
execution, negation, and veracity bounds over random percepts for every bundled concept."""

from __future__ import annotations

import math

import pytest
from conftest import KB, ROVER, ROVER_SKILLS, kb_from, rover_percepts
from hypothesis import given, settings
from hypothesis import strategies as st

from pug.beliefs import Inference
from pug.state import Goal, StateProcessor
from pug.syntax import ast
from pug.task import TaskPlanner

THINGS = """
(control thing ^push :max 2.0)
(control thing ^spin :max 1.0)

(concept (near ^id (?a ?b))
  :elements ((thing ^id ?a ^x ?x) (mark ^id ?b ^x ?m))
  :binds ((?g (abs (- ?m ?x))))
  :veracity (clamp (- 1.0 ?g) 0.0 1.0))

(concept (far ^id (?a ?b))
  :elements ((thing ^id ?a) (mark ^id ?b))
  :conditions ((not (near ^id (?a ?b)))))

(concept (level ^id ?a)
  :elements ((thing ^id ?a ^tilt ?t))
  :veracity (clamp (- 1.0 (abs ?t)) 0.0 1.0))

(skill (shove ?a ?b)
  :elements ((thing ^id ?a) (mark ^id ?b))
  :control ((thing ^id ?a ^push +))
  :target (near ^id (?a ?b)))

(skill (pull ?a ?b)
  :elements ((thing ^id ?a) (mark ^id ?b))
  :control ((thing ^id ?a ^push -))
  :target (near ^id (?a ?b)))

(skill (nudge ?a ?b)
  :elements ((thing ^id ?a) (mark ^id ?b))
  :control ((thing ^id ?a ^push (* 3.0 $MISMATCH)))
  :target (near ^id (?a ?b)))

(skill (level-out ?a)
  :elements ((thing ^id ?a))
  :control ((thing ^id ?a ^spin -))
  :target (level ^id ?a))
"""


@pytest.fixture
def things(kb_text):
    kb = kb_text(THINGS)
    inference = Inference(kb)
    return inference, StateProcessor(kb, inference)


def thing_state(inference, *, x=0.0, tilt=0.0, marks=(("M1", 0.25),), things=("T1",)):
    percepts = {
        "thing": [{"id": t, "x": x, "tilt": tilt} for t in things],
        "mark": [{"id": m, "x": mx} for m, mx in marks],
    }
    return inference.infer(percepts)


def intentions(processor, state, skill, goal=None):
    return processor.skills[skill].instances(state, goal)


# ---------------------------------------------------------------- the control rule


@pytest.mark.parametrize(
    ("gap", "skill", "expected"),
    [(0.25, "shove", 0.5), (0.25, "pull", -0.5), (0.0, "shove", 0.0), (0.9, "pull", -1.8), (1.5, "shove", 2.0)],
)
def test_qualitative_control_is_sign_times_max_times_mismatch(things, gap, skill, expected):
    inference, processor = things
    state = thing_state(inference, marks=(("M1", gap),))
    v = state.veracity("near", ("T1", "M1"))
    assert v == pytest.approx(max(0.0, 1.0 - gap))
    (i,) = intentions(processor, state, skill, Goal("near", ("T1", "M1")))
    sign = 1.0 if skill == "shove" else -1.0
    assert processor.controls([i], state) == {("T1", "push"): pytest.approx(sign * 2.0 * (1.0 - v))}
    assert processor.controls([i], state)[("T1", "push")] == pytest.approx(expected)


def test_contributions_add_up(things):
    inference, processor = things
    state = thing_state(inference, tilt=0.5, marks=(("M1", 0.75), ("M2", 0.5)))
    shove_m1 = intentions(processor, state, "shove", Goal("near", ("T1", "M1")))
    pull_m2 = intentions(processor, state, "pull", Goal("near", ("T1", "M2")))
    level = intentions(processor, state, "level-out")
    out = processor.controls(shove_m1 + pull_m2 + level, state)
    assert out[("T1", "push")] == pytest.approx(2.0 * 0.75 - 2.0 * 0.5)
    assert out[("T1", "spin")] == pytest.approx(-1.0 * 0.5)


def test_sums_are_clamped_to_the_declared_maximum(things):
    inference, processor = things
    state = thing_state(inference, marks=(("M1", 0.9), ("M2", 0.8)))
    both = intentions(processor, state, "shove")
    assert len(both) == 2
    assert processor.controls(both, state) == {("T1", "push"): 2.0}  # 1.8 + 1.6 clamped
    backward = intentions(processor, state, "pull")
    assert processor.controls(backward, state) == {("T1", "push"): -2.0}


def test_clamping_is_per_entity(things):
    inference, processor = things
    state = thing_state(inference, things=("T1", "T2"), marks=(("M1", 0.9),))
    out = processor.controls(intentions(processor, state, "shove"), state)
    assert out == {("T1", "push"): pytest.approx(1.8), ("T2", "push"): pytest.approx(1.8)}


def test_pug_u_numeric_control_reads_mismatch(things):
    inference, processor = things
    state = thing_state(inference, marks=(("M1", 0.25),))
    (i,) = intentions(processor, state, "nudge")
    assert processor.controls([i], state) == {("T1", "push"): pytest.approx(3.0 * 0.25)}
    state = thing_state(inference, marks=(("M1", 0.9),))
    (i,) = intentions(processor, state, "nudge")
    assert processor.controls([i], state) == {("T1", "push"): 2.0}  # 2.7, clamped


def test_table_1b_skill_beside_the_rover_kb(kb_text):
    """The paper's PUG/U move-to (Table 1 (b)): move-rate = 0.5 x $MISMATCH, at most 0.1."""
    kb = kb_text(f"""
        (include "{ROVER}")
        (skill (move-to ?r ?o)
          :elements ((robot ^id ?r) (object ^id ?o))
          :control ((robot ^id ?r ^move-rate (* 0.5 $MISMATCH)))
          :target (robot-at ^id (?r ?o)))
        """)
    inference = Inference(kb)
    processor = StateProcessor(kb, inference)
    for d, expected in [(1.55, 0.05), (1.05, 0.025), (3.0, 0.1)]:
        state = inference.infer(rover_percepts([("O1", "target", d, 0.0, 0.4)]))
        (i,) = processor.skills["move-to"].instances(state)
        assert processor.controls([i], state) == {("R1", "move-rate"): pytest.approx(expected)}


def test_the_papers_section_3_1_example(kb_text):
    """Maximum move-rate 2.0, target veracity 0.8: 1.0 x 2.0 x (1 - 0.8) = 0.4."""
    kb = kb_text("""
        (control robot ^move-rate :max 2.0)
        (concept (robot-at ^id (?r ?o))
          :elements ((robot ^id ?r) (object ^id ?o ^v ?v))
          :veracity ?v)
        (skill (move-to ?r ?o)
          :elements ((robot ^id ?r) (object ^id ?o))
          :control ((robot ^id ?r ^move-rate +))
          :target (robot-at ^id (?r ?o)))
        """)
    inference = Inference(kb)
    processor = StateProcessor(kb, inference)
    state = inference.infer({"robot": [{"id": "r1"}], "object": [{"id": "o1", "v": 0.8}]})
    (i,) = processor.skills["move-to"].instances(state)
    assert processor.controls([i], state) == {("r1", "move-rate"): pytest.approx(0.4)}


def test_negated_condition_is_one_minus_veracity(things):
    inference, _ = things
    for gap in (0.0, 0.3, 0.75, 2.0):
        state = thing_state(inference, marks=(("M1", gap),))
        assert state.veracity("far", ("T1", "M1")) == pytest.approx(1.0 - state.veracity("near", ("T1", "M1")))


# ---------------------------------------------------------------- §3.3 principles


@pytest.fixture(scope="module")
def rover():
    kb = kb_from(ROVER_SKILLS)
    inference = Inference(kb)
    processor = StateProcessor(kb, inference)
    return inference, processor, TaskPlanner(processor)


def plan(rover, angle, distance=3.0):
    inference, processor, planner = rover
    state = inference.infer(rover_percepts([("O1", "target", distance, angle, 0.4)]))
    (tree,) = planner.plan([Goal("robot-at", ("R1", "O1"))], state, 0.99)
    return state, tree, [i.text() for i in tree.executing()]


def test_affordance_zero_runs_the_supporting_skill_only(rover):
    """§3.3 first principle: move-to's affordance is 0, so it waits and turn-right-to runs."""
    state, tree, running = plan(rover, 90.0)
    assert state.veracity("affords-move-to", ("R1", "O1")) == 0.0
    assert running == ["(turn-right-to R1 O1)"]
    (option,) = tree.options
    assert option.intention.text() == "(move-to R1 O1)" and not option.executing
    assert [sub.goal.text() for sub in option.subgoals] == ["(affords-move-to ^id (R1 O1))"]


def test_left_of_the_robot_turns_left(rover):
    _, _, running = plan(rover, -120.0)
    assert running == ["(turn-left-to R1 O1)"]


@pytest.mark.parametrize(("angle", "turn"), [(30.0, "turn-right-to"), (-30.0, "turn-left-to")])
def test_partial_affordance_runs_both_in_parallel(rover, angle, turn):
    """§3.3 second principle: affordance in (0, 1), so move-to runs and so does a turn."""
    state, _, running = plan(rover, angle)
    assert 0.0 < state.veracity("affords-move-to", ("R1", "O1")) < 1.0
    assert sorted(running) == sorted(["(move-to R1 O1)", f"({turn} R1 O1)"])
    _, processor, _ = rover
    _, tree, _ = plan(rover, angle)
    controls = processor.controls(tree.executing(), state)
    assert controls[("R1", "move-rate")] > 0.0
    assert math.copysign(1.0, controls[("R1", "turn-rate")]) == math.copysign(1.0, angle)


def test_full_affordance_runs_the_skill_alone(rover):
    state, tree, running = plan(rover, 0.0)
    assert state.veracity("affords-move-to", ("R1", "O1")) == 1.0
    assert running == ["(move-to R1 O1)"]
    assert tree.options[0].subgoals == []


def test_an_achieved_goal_needs_nothing(rover):
    _, tree, running = plan(rover, 0.0, distance=0.55)
    assert running == [] and tree.veracity == 1.0


# ---------------------------------------------------------------- veracity bounds

BUNDLED_KBS = [ROVER_SKILLS, KB / "cart-skills.pug"]

RANGES = {  # physically sensible ranges by attribute name; anything else: +-20
    "distance": (0.0, 15.0),
    "angle": (-180.0, 180.0),
    "radius": (0.05, 1.0),
    "fuel": (0.0, 50.0),
    "move-rate": (-0.1, 0.1),
    "turn-rate": (-5.0, 5.0),
    "force": (-1.0, 1.0),
}


def _entity_shapes(kb):
    """type -> {attr: constants seen for it (empty: a number)} over every concept's elements."""
    shapes: dict[str, dict[str, set]] = {}
    for concept in kb.concepts.values():
        for pattern in concept.elements:
            attrs = shapes.setdefault(pattern.type, {})
            for slot in pattern.slots:
                seen = attrs.setdefault(slot.attr, set())
                if isinstance(slot.value, ast.Sym):
                    seen.add(slot.value.name)
    return shapes


@st.composite
def percepts_for(draw, shapes):
    out = {}
    for etype, attrs in sorted(shapes.items()):
        rows = []
        for k in range(draw(st.integers(1, 3))):
            row = {"id": f"{etype}{k}"}
            for attr, constants in sorted(attrs.items()):
                if attr == "id":
                    continue
                if constants:
                    row[attr] = draw(st.sampled_from(sorted(constants)))
                else:
                    lo, hi = RANGES.get(attr, (-20.0, 20.0))
                    row[attr] = draw(st.floats(lo, hi, allow_nan=False))
            rows.append(row)
        out[etype] = rows
    return out


@pytest.mark.parametrize("path", BUNDLED_KBS, ids=lambda p: p.name)
def test_every_bundled_veracity_lies_in_0_1(path):
    kb = kb_from(path)
    inference = Inference(kb)
    shapes = _entity_shapes(kb)
    seen: set[str] = set()

    @settings(max_examples=200, deadline=None)
    @given(percepts_for(shapes))
    def check(percepts):
        state = inference.infer(percepts)
        for b in state.all():
            seen.add(b.predicate)
            assert 0.0 <= b.veracity <= 1.0, (b.text(), b.veracity)
            assert math.isfinite(b.utility)

    check()
    assert seen == set(kb.concepts)  # every concept was exercised


def test_a_control_pattern_may_set_two_attributes_and_use_condition_bindings():
    """(robot ^id ?r ^move-rate + ^turn-rate ?k): both attributes are set, and ?k, bound
    only by the skill's :conditions, is available to the control expression."""
    from pug.beliefs import Inference
    from pug.memory import KnowledgeBase
    from pug.state import Goal, StateProcessor
    from pug.syntax.loader import parse_text

    kb = KnowledgeBase()
    for form in parse_text(
        """
(control robot ^move-rate :max 0.1)
(control robot ^turn-rate :max 5.0)
(concept (near ^id ?r) :elements ((robot ^id ?r ^gap ?g)) :veracity (- 1.0 ?g))
(concept (gain ^id ?r ^k ?k) :elements ((robot ^id ?r ^k ?k)) :veracity 1.0)
(skill (both ?r) :elements ((robot ^id ?r)) :conditions ((gain ^id ?r ^k ?k))
  :control ((robot ^id ?r ^move-rate + ^turn-rate (* ?k $MISMATCH))) :target (near ^id ?r))
"""
    ).forms:
        kb.add(form)
    processor = StateProcessor(kb, Inference(kb))
    state = processor.inference.infer({"robot": [{"id": "R1", "gap": 0.5, "k": 4.0}]})
    [intention] = processor.skills["both"].instances(state, Goal("near", "R1"))
    controls = processor.controls([intention], state)
    assert controls == {("R1", "move-rate"): 0.1 * 0.5, ("R1", "turn-rate"): 4.0 * 0.5}
