"""Belief inference: the generated join code agrees with the reference matcher."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from pug.beliefs import Inference
from pug.session import bundled
from pug.syntax.loader import load, parse_text

# the rover kb, the hand skills' concepts, and a concept over concepts with negation
KB = load([bundled("kb/rover-skills.pug")])
for form in parse_text(
    """
(concept (clear-way ^id (?r ?o)) :elements ((robot ^id ?r) (object ^id ?o ^type target))
  :conditions ((robot-at ^id (?r ?o)) (not (in-collision-cone ^id (?r ?o)))))
(concept (any-danger ^id ?r) :elements ((robot ^id ?r))
  :conditions ((robot-colliding ^id (?r ?o))))
"""
).forms:
    KB.add(form)
INFERENCE = Inference(KB)

objects = st.lists(
    st.tuples(
        st.sampled_from(["target", "obstacle"]),
        st.floats(0.0, 12.0),
        st.floats(-200.0, 200.0),
        st.floats(0.1, 0.5),
    ),
    min_size=1,
    max_size=6,
)


def percepts(objs):
    return {
        "robot": [{"id": "R1", "radius": 0.15, "fuel": 10.0, "move-rate": 0.0, "turn-rate": 0.0}],
        "object": [
            {"id": f"O{i}", "type": t, "distance": d, "angle": a, "radius": r} for i, (t, d, a, r) in enumerate(objs)
        ],
    }


@settings(max_examples=200, deadline=None)
@given(objs=objects)
def test_generated_joins_agree_with_the_reference_matcher(objs):
    fast = INFERENCE.infer(percepts(objs))
    slow = INFERENCE.infer_reference(percepts(objs))
    assert fast.layer is not None and slow.layer is None
    as_dict = lambda s: {b.key: (b.veracity, b.utility, b.slots) for b in s.all()}  # noqa: E731
    assert as_dict(fast) == as_dict(slow)


@settings(max_examples=200, deadline=None)
@given(objs=objects)
def test_every_veracity_lies_in_0_1(objs):
    state = INFERENCE.infer(percepts(objs))
    for b in state.all():
        assert 0.0 <= b.veracity <= 1.0


def test_negated_condition_counts_one_minus_veracity_and_one_when_absent():
    state = INFERENCE.infer(percepts([("target", 3.0, 0.0, 0.4), ("obstacle", 1.0, 0.0, 0.3)]))
    cone = state.veracity("in-collision-cone", ("R1", "O1"))
    assert cone > 0.5
    # O0 is the target: no cone belief for it (cones are for obstacles), so (not ...) is 1
    assert state.veracity("clear-way", ("R1", "O0")) == state.veracity("robot-at", ("R1", "O0"))


def test_a_concept_over_concepts_is_inferred_after_them():
    state = INFERENCE.infer(percepts([("obstacle", 0.44, 0.0, 0.3)]))  # overlapping
    assert state.veracity("robot-colliding", ("R1", "O0")) == 1.0
    assert state.veracity("any-danger", "R1") == 1.0
