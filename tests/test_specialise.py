"""The code specialised to a layout of entities (pug.joins.Layer) agrees with the generic
matcher, the reference, for concepts, motives and processes; it is rebuilt when the
layout changes; and a failure inside it is never silently absorbed."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pug import joins
from pug.beliefs import Inference
from pug.errors import PugError
from pug.joins import GeneratedCodeError, _part
from pug.session import bundled
from pug.state import StateProcessor
from pug.syntax.loader import load, parse_text

# the rover kb with the hand skills, plus structures the bundled files do not use:
# negation, a condition binding a new variable, a negated percept condition, a motive
# over concepts, a process with :conditions (first match per element match only), a
# concept over two objects whose blocks share their rows' terms (abreast: a block whose
# condition fails skips its binds, so what they compute is not kept for later blocks;
# a guarded division stays guarded)
EXTRA = """
(concept (clear-way ^id (?r ?o)) :elements ((robot ^id ?r) (object ^id ?o ^type target))
  :conditions ((robot-at ^id (?r ?o)) (not (in-collision-cone ^id (?r ?o)))))
(concept (safe ^id (?r ?o)) :elements ((robot ^id ?r) (object ^id ?o))
  :conditions ((not (in-collision-cone ^id (?r ?o)))))
(concept (any-danger ^id ?r) :elements ((robot ^id ?r))
  :conditions ((robot-colliding ^id (?r ?o))))
(concept (sees-target ^id ?r) :elements ((robot ^id ?r))
  :conditions ((object ^type target ^distance ?d))
  :veracity (- 1.0 (/ ?d 20.0)))
(concept (alone ^id ?r) :elements ((robot ^id ?r))
  :conditions ((not (object ^type obstacle))))
(concept (near ^id (?r ?o) ^gap ?g)
  :elements ((robot ^id ?r ^radius ?rr) (object ^id ?o ^distance ?d ^radius ?or))
  :binds ((?g (- ?d (+ ?rr ?or))))
  :veracity (- 1.0 (/ ?g 5.0)))
(concept (abreast ^id (?a ?b))
  :elements ((object ^id ?a ^distance ?da ^angle ?aa) (object ^id ?b ^distance ?db ^angle ?ab))
  :conditions ((in-collision-cone ^id (R0 ?a)))
  :binds ((?across (- (* ?da (sind ?aa)) (* ?db (sind ?ab)))))
  :veracity (cond ((> ?db 6.0) (/ (abs ?across) (- ?db 6.0))) (t (- 1.0 (/ (abs ?across) 24.0)))))
(motive (near ^id (?r ?o) ^gap ?g)
  :conditions ((clear-way ^id (?r ?o)))
  :function (* 2.0 ?g)
  :type achievement)
(process (drift ?r ?o)
  :elements ((robot ^id ?r ^move-rate ?m) (object ^id ?o ^distance ?d))
  :conditions ((near ^id (?r ?o)))
  :changes ((object ^id ?o ^distance (* 0.5 ?m))))
"""
KB = load([bundled("kb/rover-skills.pug")])
for form in parse_text(EXTRA).forms:
    KB.add(form)

obj = st.fixed_dictionaries(
    {
        "type": st.sampled_from(["target", "obstacle", "wall"]),
        "distance": st.floats(0.0, 12.0),
        "angle": st.floats(-200.0, 200.0),
        "radius": st.sampled_from([0.2, 0.3, 0.4]),
    },
    optional={"hidden": st.just(1.0)},
)
robot = st.fixed_dictionaries(
    {"move-rate": st.floats(-0.1, 0.1), "turn-rate": st.floats(-5.0, 5.0), "radius": st.just(0.15)},
)
scene = st.tuples(st.lists(robot, min_size=1, max_size=2), st.lists(obj, min_size=0, max_size=5))


def percepts(robots, objects):
    out = {"robot": [{"id": f"R{i}", "fuel": 10.0, **r} for i, r in enumerate(robots)]}
    rows = []
    for i, o in enumerate(objects):
        row = {"id": f"O{i}", **o}
        if row.pop("hidden", None):
            del row["angle"]  # an entity missing an attribute its patterns name
        rows.append(row)
    if rows:
        out["object"] = rows
    return out


def beliefs(state):
    """Everything a belief state says, in its order."""
    return [(b.key, b.veracity, b.utility, b.slots) for b in state.all()], list(state.beliefs)


@settings(max_examples=150, deadline=None)
@given(first=scene, then=scene)
def test_specialised_code_agrees_with_the_reference_on_concepts_motives_and_processes(first, then):
    inference = Inference(KB)
    processor = StateProcessor(KB, inference)
    for robots, objects in (first, then, first):  # a layout, another, the first again
        p = percepts(robots, objects)
        fast, slow = inference.infer(p), inference.infer_reference(p)
        assert fast.layer is not None
        assert beliefs(fast) == beliefs(slow)
        assert processor.predict(fast) == processor.predict_reference(slow)


@settings(max_examples=50, deadline=None)
@given(s=scene, distances=st.lists(st.floats(0.0, 12.0), min_size=5, max_size=5))
def test_code_for_a_layout_serves_every_state_of_it(s, distances):
    robots, objects = s
    inference = Inference(KB)
    for d in distances:  # the dynamic attributes change, the layout does not
        p = percepts(robots, [{**o, "distance": d} for o in objects])
        assert beliefs(inference.infer(p)) == beliefs(inference.infer_reference(p))
    assert inference.layers_built == 1


def test_a_changed_static_attribute_rebuilds_and_then_reads_it_at_run_time():
    inference = Inference(KB)
    for r in (0.2, 0.3, 0.25, 0.35):
        p = percepts(
            [{"move-rate": 0.0, "turn-rate": 0.0, "radius": 0.15}],
            [{"type": "obstacle", "distance": 1.0, "angle": 3.0, "radius": r}],
        )
        assert beliefs(inference.infer(p)) == beliefs(inference.infer_reference(p))
    assert "radius" in inference.dynamic  # it changed: no longer folded into the code
    assert inference.layers_built == 2


def test_terms_shared_between_blocks_are_computed_where_the_reference_computes_them():
    # O1 at distance 6.0 exactly: abreast's division by (- ?db 6.0) runs only where
    # ?db > 6, in every block over O1; O0 is no obstacle, so blocks over (O0 ?b) skip
    inference = Inference(KB)
    p = percepts(
        [{"move-rate": 0.1, "turn-rate": 0.0, "radius": 0.15}],
        [
            {"type": "target", "distance": 3.0, "angle": 10.0, "radius": 0.4},
            {"type": "obstacle", "distance": 6.0, "angle": -5.0, "radius": 0.3},
            {"type": "obstacle", "distance": 7.5, "angle": 2.0, "radius": 0.3},
        ],
    )
    fast, slow = inference.infer(p), inference.infer_reference(p)
    assert beliefs(fast) == beliefs(slow)
    assert sorted(fast.beliefs["abreast"]) == [(a, b) for a in ("O1", "O2") for b in ("O0", "O1", "O2")]
    # gap-blocked over (?a ?b ?c), 2 obstacles, 8 blocks: each obstacle's cosd and sind
    # are called once, not once per block that meets it (48)
    source = next(c for (name, _part), c in inference._codes.items() if name == "gap-blocked").source
    assert source.count(" * 0.017453292519943295)") == 2 * 2


def test_arithmetic_on_values_known_now_is_done_once_when_the_code_is_built():
    """near's gap is ?d - (?rr + ?or): the radii are static, so their sum is one
    constant in the code, and the beliefs are the reference's to the last bit."""
    inference = Inference(KB)
    p = percepts(
        [{"move-rate": 0.1, "turn-rate": 0.0, "radius": 0.15}],
        [{"type": "wall", "distance": 3.3, "angle": 1.0, "radius": 0.4}],
    )
    state = inference.infer(p)
    source = next(c.source for (name, _part), c in inference._codes.items() if name == "near")
    assert " + " not in source and "(x0 - _k" in source
    assert beliefs(state) == beliefs(inference.infer_reference(p))
    assert state.beliefs["near"][("R0", "O0")].slots["gap"] == 3.3 - (0.15 + 0.4)


def test_a_bug_in_generated_code_fails_loudly():
    inference = Inference(KB)
    p = percepts(
        [{"move-rate": 0.0, "turn-rate": 0.0, "radius": 0.15}],
        [{"type": "target", "distance": 3.0, "angle": 0.0, "radius": 0.4}],
    )
    inference.infer(p)

    def broken(_p):
        raise KeyError("a generator bug")

    inference.last_layer.infer = broken
    with pytest.raises(GeneratedCodeError, match="reference did not"):
        inference.infer(p)


def test_a_users_fault_in_specialised_code_is_reported_where_it_is():
    kb = load([bundled("kb/rover.pug")])
    kb.add(
        parse_text(
            "(concept (odd ^id ?o) :elements ((object ^id ?o ^distance ?d)) :veracity (/ 1.0 (- ?d 3.0)))"
        ).forms[0]
    )
    inference = Inference(kb)
    p = percepts(
        [{"move-rate": 0.0, "turn-rate": 0.0, "radius": 0.15}],
        [{"type": "target", "distance": 3.0, "angle": 0.0, "radius": 0.4}],
    )
    with pytest.raises(PugError, match="division by zero") as info:
        inference.infer(p)
    assert not isinstance(info.value, GeneratedCodeError)


def test_a_conditioned_process_on_the_looped_path_applies_once_per_element_match():
    # a tuple on an attribute that keeps changing cannot be unrolled: the layer loops,
    # and each element match must still get its own (first) condition match
    kb = load([bundled("kb/rover-skills.pug")])
    for form in parse_text(
        EXTRA
        + """(process (tagged ?r ?o)
  :elements ((robot ^id ?r ^move-rate ?m) (object ^id ?o ^distance ?d ^tag (?a ?b)))
  :conditions ((near ^id (?r ?o)))
  :changes ((object ^id ?o ^distance (* 0.25 ?m))))"""
    ).forms:
        kb.add(form)
    inference = Inference(kb)
    processor = StateProcessor(kb, inference)
    for tags in (((1, 2), (1, 2)), ((3, 4), (5, 6)), ((7, 8), (9, 1))):
        objects = [{"type": "target", "distance": 1.0, "angle": 0.0, "radius": 0.3, "tag": t} for t in tags]
        p = percepts([{"move-rate": 0.1, "turn-rate": 0.0, "radius": 0.15}], objects)
        assert processor.predict(inference.infer(p)) == processor.predict_reference(inference.infer_reference(p))
    assert "tag" in inference.dynamic  # the looped path was taken


GROWN = "(concept (far ^id (?r ?o)) :elements ((robot ^id ?r) (object ^id ?o ^distance ?d)) :veracity (/ ?d 12.0))"
SUBSET = frozenset({"near", "clear-way"})  # what a simulation might ask for (closed over its inputs)


@settings(max_examples=40, deadline=None)
@given(s=scene)
def test_a_grown_kb_keeps_the_code_of_unchanged_subsets_and_it_still_agrees(s):
    """After learning adds a concept, the code for subsets of unchanged concepts is
    kept (not built again) and agrees with the reference of the grown kb; a subset
    whose concept changed is built afresh."""
    import dataclasses

    p = percepts(*s)
    before = Inference(KB)
    before.infer(p, SUBSET)
    grown = KB.fork()
    grown.add(parse_text(GROWN).forms[0])
    after = Inference(grown, previous=before)
    state = after.infer(p, SUBSET)
    assert after.layers_built == 0  # kept from before
    assert beliefs(state) == beliefs(after.infer_reference(p, after.needed_for(set(SUBSET))))

    changed = KB.fork()
    near = changed.concepts["near"]
    changed.concepts["near"] = dataclasses.replace(near, veracity=parse_text("(function *x () 0.5)").forms[0].body)
    rebuilt = Inference(changed, previous=before)
    state = rebuilt.infer(p, SUBSET)
    assert rebuilt.layers_built == 1
    assert beliefs(state) == beliefs(rebuilt.infer_reference(p, rebuilt.needed_for(set(SUBSET))))


def _concept_functions(inference, only=None) -> dict:
    """Concept name -> the compiled function the last layer for `only` calls for it."""
    layer = inference._last[(None if only is None else inference._closed(only), None)]
    dynamic, rows = inference._layout_key(layer.percepts)
    return {
        name: c.fn
        for (name, part), c in inference._codes.items()
        if c.fn is not None and part == _part(c.concept, dict(rows), dynamic)
    }


@settings(max_examples=30, deadline=None)
@given(s=scene)
def test_each_concepts_code_is_compiled_once_per_layout_and_shared(s):
    """The full layer, a subset and the layers of the grown kb call one compiled
    function per concept and layout; a concept whose form changed gets its own; every
    one of them agrees with the reference."""
    import dataclasses

    p = percepts(*s)
    before = Inference(KB)
    full = before.infer(p)
    shared = _concept_functions(before)
    before.infer(p, SUBSET)
    assert _concept_functions(before, SUBSET) == shared  # the subset compiled nothing new
    assert beliefs(full) == beliefs(before.infer_reference(p))

    grown = KB.fork()
    grown.add(parse_text(GROWN).forms[0])
    after = Inference(grown, previous=before)
    state = after.infer(p)  # the full layer holds the new concept: built again
    assert after.layers_built == 1
    kept = _concept_functions(after)
    assert {n: f for n, f in kept.items() if n in shared} == shared
    assert beliefs(state) == beliefs(after.infer_reference(p))

    changed = KB.fork()
    near = changed.concepts["near"]
    changed.concepts["near"] = dataclasses.replace(near, veracity=parse_text("(function *x () 0.5)").forms[0].body)
    rebuilt = Inference(changed, previous=before)
    state = rebuilt.infer(p)
    fresh = _concept_functions(rebuilt)
    if "near" in shared:
        assert fresh["near"] is not shared["near"]
    assert {n: f for n, f in fresh.items() if n != "near" and n in shared} == {
        n: f for n, f in shared.items() if n != "near"
    }
    assert beliefs(state) == beliefs(rebuilt.infer_reference(p))


@settings(max_examples=40, deadline=None)
@given(s=scene, marks=st.integers(1, 3))
def test_layouts_that_differ_in_entities_a_concept_does_not_match_share_its_code(s, marks):
    """Entities of a type no element of a concept names (a world's edges coming into
    view) make a new layout, but not new code for that concept: it is compiled once
    for both, and both layouts' beliefs are the reference's."""
    robots, objects = s
    kb = KB.fork()
    kb.add(
        parse_text("(concept (marked ^id ?m) :elements ((marker ^id ?m ^distance ?d)) :veracity (/ ?d 9.0))").forms[0]
    )
    before = percepts(robots, objects)
    after = {**before, "marker": [{"id": f"M{k}", "distance": 1.0 + k} for k in range(marks)]}
    inference = Inference(kb)
    first = inference.infer(before)
    compiled = {name: c.fn for (name, _part), c in inference._codes.items()}
    second = inference.infer(after)
    assert second.layer is not first.layer  # another layout: its own layer
    now = {name: c.fn for (name, _part), c in inference._codes.items() if name != "marked"}
    assert now == {name: fn for name, fn in compiled.items() if name != "marked"}  # none compiled again
    assert len(second.beliefs["marked"]) == marks
    assert beliefs(first) == beliefs(inference.infer_reference(before))
    assert beliefs(second) == beliefs(inference.infer_reference(after))


CONTROL_KEYS = [(r, a) for r in ("R0", "R1") for a in ("move-rate", "turn-rate")]


@settings(max_examples=120, deadline=None)
@given(first=scene, then=scene, controls=st.dictionaries(st.sampled_from(CONTROL_KEYS), st.floats(-0.1, 0.1)))
def test_a_simulated_step_by_the_layouts_code_equals_controls_then_the_reference_increments(first, then, controls):
    """Layer.advance is with_controls, then the generic processes' increments (reading
    the beliefs of the state stepped from), then apply_increments: the same rows,
    values and key order; it declines controls for entities the layout lacks."""
    from pug.beliefs import BeliefState
    from pug.state import apply_increments, with_controls

    inference = Inference(KB)
    processor = StateProcessor(KB, inference)
    attrs = KB.control_attrs()
    for robots, objects in (first, then):
        p = percepts(robots, objects)
        state = inference.infer(p)
        assert state.layer.advance is not None
        controlled = with_controls(p, controls, attrs)
        expected = apply_increments(controlled, processor.predict_reference(BeliefState(controlled, state.beliefs)))
        got = state.layer.advance(p, state.beliefs, controls)
        if any(r not in {row["id"] for row in p["robot"]} for r, _a in controls):
            assert got is None  # a control for an entity not there: another layout
            continue
        assert got == expected
        assert [(t, [list(row) for row in rows]) for t, rows in got.items()] == [
            (t, [list(row) for row in rows]) for t, rows in expected.items()
        ]


def test_every_simulated_step_of_the_obstacle_demo_runs_the_layouts_advance_code():
    from pug.session import make_session

    session = make_session(bundled("scenarios/avoid-obstacles.pug"), [bundled("kb/rover-skills.pug")], learn=False)
    session.agent.run()
    simulator = session.agent.motion.simulator
    assert simulator.states_simulated > 100
    assert simulator.composed == 0


ZEROS = """
(concept (far ^id ?o) :elements ((object ^id ?o ^distance ?d))
  :veracity (cond ((> ?d 5.0) 0.0) (t 1.0)))
(concept (far-below-zero ^id ?o) :elements ((object ^id ?o ^distance ?d))
  :veracity (cond ((> ?d 5.0) (* -1.0 0.0)) (t 1.0)))
(motive (far ^id ?o) :conditions ((object ^id ?o)) :function 3.0 :type achievement)
"""


def test_a_belief_of_veracity_zero_is_one_object_the_layouts_tables_share():
    """Most beliefs a simulated state infers are about entities far from anything, with
    veracity 0; their block makes that belief once (pug.joins.JoinCompiler.belief). A motive
    never values it (utility only above 0), a -0.0 is made as the reference makes it,
    and every state still holds exactly the reference's beliefs."""
    kb = load([bundled("kb/rover.pug")])
    for form in parse_text(ZEROS).forms:
        kb.add(form)
    inference = Inference(kb)

    def state(near: float, far: float):
        objects = [{"type": "obstacle", "distance": d, "angle": 10.0, "radius": 0.3} for d in (near, far)]
        return percepts([{"move-rate": 0.0, "turn-rate": 0.0, "radius": 0.15}], objects)

    def exactly(s):
        return [(b.key, repr(b.veracity), repr(b.utility), b.slots) for b in s.all()]

    first, second = inference.infer(state(2.0, 7.0)), inference.infer(state(3.0, 9.0))
    for p, fast in ((state(2.0, 7.0), first), (state(3.0, 9.0), second)):
        assert exactly(fast) == exactly(inference.infer_reference(p))
    assert first.get("far", "O1") is second.get("far", "O1")  # veracity 0.0 in both
    assert first.get("far", "O1").utility == 0.0
    assert first.get("far", "O0") is not second.get("far", "O0")  # veracity 1.0, valued 3.0
    assert first.get("far", "O0").utility == second.get("far", "O0").utility == 3.0
    below = first.get("far-below-zero", "O1")
    assert repr(below.veracity) == "-0.0" and below is not second.get("far-below-zero", "O1")


def test_a_structure_over_more_combinations_than_the_limit_is_compiled_with_loops(monkeypatch):
    """Unrolled code grows with the entity combinations a structure matches, as their
    cube for one over three entities (gap-blocked over 100 obstacles: 10^6 blocks, more
    memory than the machine has). Past joins.UNROLL_LIMIT the structure gets the looped
    code instead, and agrees with the reference as the unrolled code does."""
    monkeypatch.setattr(joins, "UNROLL_LIMIT", 5)
    inference = Inference(KB)
    objects = [{"type": "obstacle", "distance": 1.0 + k, "angle": 10.0 * k, "radius": 0.3} for k in range(4)]
    p = percepts([{"move-rate": 0.05, "turn-rate": 1.0, "radius": 0.15}], objects)
    fast, slow = inference.infer(p), inference.infer_reference(p)
    assert beliefs(fast) == beliefs(slow)
    sources = {c.concept.name: c.source for c in inference._codes.values()}
    assert "for " in sources["abreast"]  # 4 x 4 pairs of objects: looped
    assert "for " not in sources["robot-too-close"]  # 4 robot-object pairs: unrolled
