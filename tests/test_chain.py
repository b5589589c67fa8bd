"""Issue 9, case 7: the chain stage (pug/learn/chain.py) on its own — a target whose
level a driven rate moves is judged at the level's rest point."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pug.expr import FunctionLibrary, compile_expr
from pug.learn.chain import settle
from pug.learn.retrieve import retrieve
from pug.learn.target import analyse_target
from pug.state import Goal
from pug.syntax.loader import load

DOMAINS = Path(__file__).parent / "domains"


@cache
def chain_of(domain: str, goal: Goal):
    kb = load([DOMAINS / f"{domain}.pug"])
    target = analyse_target(kb, goal)
    return kb, target, settle(kb, target, retrieve(kb, target, goal.text()), goal.text())


def rest_function(kb, chain):
    """The learned *T-rest function, compiled, called with keyword values."""
    fn = chain.target.functions[-1]
    assert fn.name.endswith("-rest")
    library = FunctionLibrary({**kb.functions, **{f.name: f for f in chain.target.functions}})
    compiled = compile_expr(chain.target.core, library)
    return fn, lambda **env: compiled(env)


PARKED = Goal("parked", ("C1", "M1"))


def test_a_level_moved_by_a_driven_rate_is_judged_at_rest():
    kb, target, chain = chain_of("momentum", PARKED)
    assert chain is not None and chain.target.ahead == target.ahead + 1
    fn, rest = rest_function(kb, chain)
    assert fn.name == "*parked-rest" and set(fn.params) == {"p", "v", "x"}
    assert dict(chain.rates) == {"v": 0.0}
    # at rest the rest point is where the cart is: the target's own core
    core = compile_expr(target.core, FunctionLibrary({**kb.functions, **{f.name: f for f in target.functions}}))
    assert rest(p=3.0, v=0.0, x=1.0) == pytest.approx(core({"p": 3.0, "v": 0.0, "x": 1.0}))
    # rolling toward the mark puts the rest point nearer it; rolling away, farther
    assert rest(p=3.0, v=0.1, x=1.0) > rest(p=3.0, v=0.0, x=1.0) > rest(p=3.0, v=-0.1, x=1.0)
    # too fast, the rest point is past the mark: worse than arriving slowly
    assert rest(p=3.0, v=0.6, x=2.0) < rest(p=3.0, v=0.1, x=2.0)


def test_a_target_that_a_control_changes_directly_is_no_chain():
    kb = load([DOMAINS / "tuner.pug"])
    goal = Goal("tuned", ("R1", "S1"))
    target = analyse_target(kb, goal)
    assert settle(kb, target, retrieve(kb, target, goal.text()), goal.text()) is None


def test_the_rate_rests_where_the_level_stops_moving():
    """Clay hardens only above 500 degrees: the temperature rests at 500, and below it
    heating toward 500 shows as progress at the rest point (the increment unclipped)."""
    kb, _target, chain = chain_of("kiln", Goal("hardened", "P1"))
    assert chain is not None
    assert dict(chain.rates) == {"c": pytest.approx(500.0)}
    _fn, rest = rest_function(kb, chain)
    assert rest(h=0.0, c=100.0) > rest(h=0.0, c=20.0)
    assert rest(h=0.2, c=700.0) > rest(h=0.2, c=600.0) > rest(h=0.2, c=500.0)


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(
    v=st.floats(0.0, 1.0),
    x=st.floats(-3.0, 3.0),
)
def test_the_projection_never_stops_short_of_a_braking_run(v, x):
    """Braking the cart at the projection's own deceleration, step by step as the
    processes move it (position by the old velocity, the velocity stopped exactly at
    0), it comes to rest no farther than the rest point projected: the projection is
    conservative, so a skill that stops helping there leaves room to brake."""
    kb, _target, chain = chain_of("momentum", PARKED)
    _fn, rest = rest_function(kb, chain)
    far = 50.0  # the mark far ahead: the core at rest reads the rest position linearly
    projected = far - 4.0 * (1.0 - rest(p=far, v=v, x=x))
    error = 1.0 - max(0.0, min(1.0, 1.0 - abs(far - x) / 4.0))
    decel = 0.5 * 0.1 * max(0.01, error)
    pos, vel = x, v
    for _ in range(100_000):
        if vel <= 0.0:
            break
        pos, vel = pos + vel, max(0.0, vel - decel)
    assert pos <= projected + 1e-9
