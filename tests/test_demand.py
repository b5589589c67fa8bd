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
from pug.session import bundled
from pug.state import Goal
from pug.sweep import Spec, _load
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
