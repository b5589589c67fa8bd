"""The learner's caches of knowledge-only stages (pug/learn/cache.py, issue 11): a run
whose caches were filled by other runs (as a sweep worker's are by earlier instances)
learns exactly what a run with empty caches learns, and behaves the same."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pug.agent import Agent
from pug.learn import _ANALYSED as ANALYSED
from pug.learn import Learner, analyse, cache
from pug.session import bundled, load_checked
from pug.syntax import ast
from pug.syntax.printer import print_form
from pug.worlds import WORLDS

_LOADED: dict[str, tuple] = {}


def _family(name: str):
    """(kb, sampler) of a family (bundled, or a file), loaded once (as a sweep worker
    does)."""
    if name not in _LOADED:
        from pug.expr import FunctionLibrary
        from pug.families import Sampler

        path = name if name.endswith(".pug") else str(bundled(f"scenarios/families/{name}.pug"))
        kb, modules = load_checked([path])
        family = next(f for m in modules for f in m.forms if isinstance(f, ast.Family))
        _LOADED[name] = (kb, Sampler(family, FunctionLibrary(kb.functions)))
    return _LOADED[name]


def _run(name: str, seed: int) -> tuple:
    """What a run of one instance shows: its outcome and every learned form's text."""
    kb0, sampler = _family(name)
    scenario = sampler.instance(seed)
    kb = kb0.fork()
    agent = Agent(kb, scenario, WORLDS[scenario.world](scenario, kb), learner=Learner(kb, scenario=scenario.name))
    r = agent.run()
    return (r.achieved, r.cycles, r.reason, r.collisions, r.fuel, r.failures, [print_form(f) for f in kb.learned])


def _cold() -> None:
    cache.clear()
    analyse._BOUNDS.clear()


def _warm_equals_cold(name: str, seed: int, others: list[tuple[str, int]]) -> None:
    _cold()
    cold = _run(name, seed)
    _cold()
    for other in others:
        _run(*other)
    hits = ANALYSED.hits
    warm = _run(name, seed)
    assert ANALYSED.hits > hits  # the warm run did use what the others left
    assert warm == cold


@settings(max_examples=5, deadline=None)
@given(seed=st.integers(0, 10_000), other=st.integers(0, 10_000))
def test_approach_learns_the_same_with_warm_caches(seed, other):
    _warm_equals_cold("approach", seed, [("approach", other)])


def test_obstacles_learns_the_same_with_warm_caches():
    _warm_equals_cold("obstacles", 3, [("obstacles", 840)])  # seven skills learned; two cheap instances


DOMAINS = Path(__file__).parent / "domains" / "families"


def test_other_knowledge_leaves_nothing_behind():
    """Caches filled from other knowledge (other processes, concepts, functions) are
    not what this knowledge's run reads."""
    others = [(str(DOMAINS / "thermostat-heat.pug"), 0), (str(DOMAINS / "kiln.pug"), 0), ("approach", 0)]
    for name in ("cistern.pug", "lamp.pug"):
        _warm_equals_cold(str(DOMAINS / name), 0, [*others, (str(DOMAINS / name), 1)])


def _renamed(concept: ast.Concept, name: str, **changes) -> ast.Concept:
    return dataclasses.replace(concept, head=dataclasses.replace(concept.head, type=name), **changes)


def test_content_key_loaded_forms_by_identity_learned_by_value():
    kb0, _sampler = _family("approach")
    a, b = kb0.fork(), kb0.fork()
    assert a.content_key() is b.content_key()  # forks share the loaded forms' key
    concept = next(iter(kb0.concepts.values()))
    a.learn(_renamed(concept, "copy"))
    b.learn(_renamed(concept, "copy", comment="learned elsewhere"))
    assert a.content_key() == b.content_key() and hash(a.content_key()) == hash(b.content_key())
    assert a.content_key() != kb0.content_key()
    c = kb0.fork()
    c.learn(_renamed(concept, "copy", veracity=ast.Num(1.0)))
    assert c.content_key() != a.content_key()
    # loaded forms count by identity: equal knowledge loaded again is another key
    kb1, _modules = load_checked([str(bundled("scenarios/families/approach.pug"))])
    assert kb1.content_key() != kb0.content_key()


def test_a_fork_keeps_its_own_learned_texts():
    kb0, _sampler = _family("approach")
    before = dict(kb0.sources)
    a = kb0.fork()
    a.learn(_renamed(next(iter(kb0.concepts.values())), "copy"))
    assert kb0.sources == before and len(a.sources) == len(before) + 1


@pytest.fixture(autouse=True)
def _empty_caches_after():
    yield
    _cold()


def test_kept_stages_equal_their_uncached_values_across_knowledge():
    """Asked in turn over several knowledge bases, twice, each kept stage gives what
    computing it afresh gives."""
    from pug.expr import FunctionLibrary

    kbs = [_family(str(DOMAINS / f"{n}.pug"))[0] for n in ("cistern", "lamp", "kiln", "bolt")]
    kbs.append(_family("obstacles")[0])
    for _round in range(2):
        for kb in kbs:
            library = FunctionLibrary(kb.functions)
            assert analyse.changeable(kb, library) == analyse._changeable(kb, library)
            for concept in kb.concepts.values():
                assert analyse._landmarks(concept, library) == analyse._landmarks_of(concept, library)
