"""Demand-driven inference (docs/architecture.md, "The specialised cycle"): a decision
cycle infers only the concepts something reads this cycle, closed over what they
read; every value it reads is the one full inference gives, a run is the same run,
and a reader of every belief (a record's `beliefs`, the learner, the detour's choice)
sees them all."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_specialise import KB, beliefs, percepts, scene

from pug.agent import Agent
from pug.beliefs import Inference
from pug.learn import Learner
from pug.motion import MotionPlanner
from pug.session import bundled
from pug.simulate import Simulator
from pug.state import Goal
from pug.sweep import Spec, _load
from pug.syntax.loader import load
from pug.worlds import WORLDS

CONCEPTS = sorted(KB.concepts)


def _tables(state, names):
    return {n: [(b.key, b.veracity, b.utility, b.slots) for b in state.beliefs[n].values()] for n in names}


@settings(max_examples=100, deadline=None)
@given(s=scene, wanted=st.sets(st.sampled_from(CONCEPTS), max_size=4))
def test_a_subset_infers_what_full_inference_does_and_completes_to_it(s, wanted):
    inference = Inference(KB)
    p = percepts(*s)
    state = inference.infer(p, frozenset(wanted))
    closed = inference.needed_for(set(wanted))
    assert set(state.beliefs) == closed  # just those and what they read
    reference = inference.infer_reference(p)
    assert _tables(state, closed) == _tables(reference, closed)
    assert _tables(inference.infer_reference(p, wanted), closed) == _tables(reference, closed)
    assert beliefs(inference.complete(state)) == beliefs(reference)  # every concept, in order


def _agent(family: str, seed: int, *, full: bool = False) -> Agent:
    kb0, _family, sampler, _files = _load(Spec(str(bundled(f"scenarios/families/{family}.pug"))))
    scenario = sampler.instance(seed)
    kb = kb0.fork()
    agent = Agent(kb, scenario, WORLDS[scenario.world](scenario, kb), learner=Learner(kb, scenario=scenario.name))
    if full:
        agent._demand = lambda: None  # the reference: every concept, every cycle
    return agent


def test_the_rover_cycle_leaves_out_the_gap_concepts_until_a_detour_reads_them():
    agent = _agent("obstacles", 0)
    demand = agent._demand()
    assert demand is not None
    assert {"robot-at", "robot-colliding", "in-collision-cone", "robot-penetrating"} <= demand
    assert not {"robot-in-gap", "gap-blocked"} & demand  # only the detour reads them
    agent.motion.detour = Goal("robot-in-gap", ("R1", "B1", "B2"))
    assert agent._demand() is None  # with the gap concepts, the rover kb's every concept


@pytest.mark.parametrize("family, seed", [("obstacles", 1), ("obstacles", 4)])
def test_a_run_inferring_on_demand_is_the_run_inferring_everything(family, seed):
    """Every cycle: the same intentions and controls, every value read equal to the
    reference matcher's full inference, every belief in the record; the same result
    and the same learned forms."""
    lazy, full = _agent(family, seed), _agent(family, seed, full=True)
    partial = 0
    while lazy.result is None:
        a, b = lazy.step(), full.step()
        assert (a.cycle, a.intentions, a.controls) == (b.cycle, b.intentions, b.controls)
        read = list(a.state.beliefs)
        partial += len(read) < len(b.state.beliefs)
        reference = a._inference.infer_reference(a.state.percepts)
        assert _tables(a.state, read) == _tables(reference, read)
        assert a.beliefs == b.beliefs  # a record's beliefs are all of them
    assert full.result is not None and lazy.result == full.result
    assert [str(f) for f in lazy.kb.learned] == [str(f) for f in full.kb.learned]
    assert partial > 0  # the cycle did leave concepts out


IDS = [(f"R{r}", f"O{o}") for r in range(2) for o in range(5)]


@settings(max_examples=40, deadline=None)
@given(s=scene, wanted=st.sets(st.sampled_from(CONCEPTS), min_size=1, max_size=4), data=st.data())
def test_a_concept_restricted_to_some_ids_infers_them_as_full_inference_does(s, wanted, data):
    """Mental simulation infers a condition only nothing else reads at the ids its
    intentions test: those beliefs are the full inference's, and no others."""
    inference = Inference(KB)
    p = percepts(*s)
    closed = inference.needed_for(set(wanted))
    read = {d for n in closed for d in inference.needed_for({n}) - {n}}  # what others read
    restricted = data.draw(st.sets(st.sampled_from(sorted(closed - read)), max_size=2))
    restrict = frozenset((n, frozenset(data.draw(st.sets(st.sampled_from(IDS), max_size=3)))) for n in restricted)
    state = inference.infer(p, frozenset(wanted), restrict or None)
    reference = inference.infer_reference(p)
    ids = dict(restrict)
    for name in closed:
        want = [b for b in reference.beliefs[name].values() if name not in ids or b.id in ids[name]]
        assert [(b.key, b.veracity, b.utility, b.slots) for b in state.beliefs[name].values()] == [
            (b.key, b.veracity, b.utility, b.slots) for b in want
        ]
    assert beliefs(inference.complete(state)) == beliefs(reference)  # completing undoes it


# ^id values of every shape the kb's concepts have: an entity, a pair, a triple
READ_IDS = [
    *(f"R{r}" for r in range(2)),
    *(f"O{o}" for o in range(5)),
    *IDS,
    *((f"O{a}", f"O{b}") for a in range(3) for b in range(3)),
    *((f"R{r}", f"O{a}", f"O{b}") for r in range(2) for a in range(3) for b in range(3)),
]


def _at(state, name, ident):
    b = state.beliefs[name].get(ident)
    return None if b is None else (b.key, b.veracity, b.utility, b.slots)


@settings(max_examples=60, deadline=None)
@given(
    s=scene,
    whole=st.sets(st.sampled_from(CONCEPTS), max_size=2),
    at=st.dictionaries(st.sampled_from(CONCEPTS), st.sets(st.sampled_from(READ_IDS), max_size=3), max_size=3),
)
def test_concepts_read_at_some_ids_infer_there_and_their_conditions_there_as_full_inference_does(s, whole, at):
    """A reader of some concepts at some ids only (a simulated goal, an intention's
    target and look-ups): what `read_at` restricts holds the full inference's beliefs
    at every id the reader and the restricted concepts' own blocks read (the
    conditions' ids, transitively), and nothing else; every other table is the full
    inference's."""
    inference = Inference(KB)
    p = percepts(*s)
    closed, restrict = inference.read_at(set(whole), {n: set(ids) for n, ids in at.items()})
    assert closed == inference.needed_for(set(whole) | set(at))
    ids = dict(restrict or ())
    assert not set(ids) & set(whole)  # what is read whole is never restricted
    state = inference.infer(p, closed, restrict)
    reference = inference.infer_reference(p)
    for name in closed:
        if name in ids:
            assert sorted(state.beliefs[name], key=repr) == sorted(
                (i for i in reference.beliefs[name] if i in ids[name]), key=repr
            )
            assert all(_at(state, name, i) == _at(reference, name, i) for i in ids[name])
        else:
            assert _tables(state, [name]) == _tables(reference, [name])
    for name, wanted in at.items():  # the reader's own look-ups see full inference's values
        assert all(_at(state, name, i) == _at(reference, name, i) for i in wanted)
    assert beliefs(inference.complete(state)) == beliefs(reference)


def test_a_detour_goal_reads_its_gap_and_the_posts_that_could_block_it_only():
    """robot-in-gap read at (R1 A B) only reads gap-blocked at (A B); once anything
    reads gap-blocked whole (a motive, a goal over it), neither is restricted below it."""
    inference = Inference(load([bundled("kb/rover.pug")]))
    goal = {"robot-in-gap": {("R1", "A", "B")}}
    closed, restrict = inference.read_at(set(), goal)
    assert {"robot-in-gap", "gap-blocked"} <= closed
    assert dict(restrict) == {"robot-in-gap": frozenset({("R1", "A", "B")}), "gap-blocked": frozenset({("A", "B")})}
    _closed, restrict = inference.read_at({"gap-blocked"}, goal)
    assert dict(restrict) == {"robot-in-gap": frozenset({("R1", "A", "B")})}
    _closed, restrict = inference.read_at({"robot-in-gap"}, goal)
    assert restrict is None


@pytest.mark.slow
def test_the_planner_judges_a_detour_the_same_with_its_goal_inferred_at_its_ids_only(monkeypatch):
    """Corridor seed 3, the robot at the wall's face pursuing the opening: every rollout
    the motion planner judges (its utility, predicted harms and value: the planner's
    score) and every choice are the same as when each simulated state infers the
    detour's goal and its conditions at every id."""
    lazy, full = _agent("corridor", 3), _agent("corridor", 3)
    needs, rollout = Simulator.needs, Simulator.rollout
    judged: dict = {id(lazy.kb): [], id(full.kb): []}

    def unrestricted(self, intentions, goals=()):
        out = needs(self, intentions, goals)
        return (out[0], None) if self.processor.kb is full.kb else out

    def recorded(self, state, intentions, goals=(), threshold=1.0, horizon=None):
        t = rollout(self, state, intentions, goals, threshold, horizon)
        harms = [(step, b.key, b.veracity, b.utility) for step, b in t.negatives]
        value = MotionPlanner.value(None, t, list(goals))
        restricted = any(s.layer.restrict for s in t.states)
        judged[id(self.processor.kb)].append((tuple(intentions), tuple(goals), t.utility, harms, value, restricted))
        return t

    monkeypatch.setattr(Simulator, "needs", unrestricted)
    monkeypatch.setattr(Simulator, "rollout", recorded)
    for _ in range(80):  # to the wall's face (tests/test_motion_detour.py, CORRIDOR_3)
        a, b = lazy.step(), full.step()
        assert (a.intentions, a.controls) == (b.intentions, b.controls)
    posts = [o["id"] for o in a.state.percepts["object"] if o["id"].startswith("L")]
    opening = Goal("robot-in-gap", ("R1", max(posts, key=lambda i: int(i[1:])), "U1"))
    for agent in (lazy, full):
        agent.motion.detour = opening
        agent.motion._restart()
    for _ in range(20):
        a, b = lazy.step(), full.step()
        assert lazy.motion.detour == opening
        assert (a.intentions, a.controls) == (b.intentions, b.controls)
    mine, reference = judged[id(lazy.kb)], judged[id(full.kb)]
    assert [r[:-1] for r in mine] == [r[:-1] for r in reference]
    assert any(r[-1] and r[1] == (opening,) and r[3] for r in mine)  # harms judged, the goal restricted
    assert not any(r[-1] and r[1] == (opening,) for r in reference)
