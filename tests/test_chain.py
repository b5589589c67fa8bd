"""Issue 9, case 7: the chain stage (pug/learn/chain.py) on its own — a target whose
level a driven rate moves is judged at the level's rest point."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from pug import algebra
from pug.cli import main
from pug.expr import FunctionLibrary, compile_expr
from pug.learn.analyse import linear_in
from pug.learn.chain import SHARE, settle
from pug.learn.retrieve import retrieve
from pug.learn.target import analyse_target
from pug.state import Goal
from pug.syntax import ast
from pug.syntax.loader import load, parse_text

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
    decel = SHARE * 0.1 * max(0.01, error)
    pos = coasted(x, v, decel)
    assert pos <= projected + 1e-9


def coasted(x: float, v: float, decel: float) -> float:
    """Where a body at x moving at v stops, braked by decel every step."""
    pos, vel = x, v
    for _ in range(100_000):
        if vel <= 0.0:
            break
        pos, vel = pos + vel, max(0.0, vel - decel)
    return pos


DOCKED = Goal("docked", ("C1", "S1"))
GRAVITY = 0.01  # hill.pug's gravity, off the car's speed every cycle


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(v=st.floats(0.0, 0.03), x=st.floats(2.0, 2.8))
def test_a_constant_force_against_the_rate_brakes_it_in_the_projection(v, x):
    """A funicular car running up its hill near the station is braked by gravity as
    well as by the projection's own (there far weaker) deceleration: the rest point it
    projects lies no nearer than where that braking stops the car, step by step, and
    no more than twice as far (ignoring gravity it lay many times farther, so a haul
    that only just beat the slope was judged as overshooting)."""
    kb, _target, chain = chain_of("hill", DOCKED)
    assert dict(chain.rates) == {"v": 0.0}
    _fn, rest = rest_function(kb, chain)
    station = 3.0  # the rest point stays short of it here, so the core reads it linearly
    projected = station - 4.0 * (1.0 - rest(p=station, v=v, x=x))
    error = abs(station - x) / 4.0
    decel = SHARE * 0.1 * max(0.01, error) + GRAVITY
    pos = coasted(x, v, decel)
    assert pos <= projected + 1e-9
    assert projected - x <= 2.0 * (pos - x) + 1e-9


@settings(max_examples=100, deadline=None, derandomize=True, database=None)
@given(v=st.floats(-0.5, -0.001), less=st.floats(0.1, 0.9), x=st.floats(2.5, 3.0))
def test_a_slide_the_force_outruns_is_judged_by_how_fast_it_slides(v, less, x):
    """Near the station the projection's braking is weaker than gravity: a car sliding
    back is never brought to rest there, so its rest point is behind it, and the
    slower it slides the better, the progress a haul that slows the slide shows."""
    kb, _target, chain = chain_of("hill", DOCKED)
    _fn, rest = rest_function(kb, chain)
    assert rest(p=3.0, v=v, x=x) < rest(p=3.0, v=0.0, x=x - 1.0)
    assert rest(p=3.0, v=v * less, x=x) > rest(p=3.0, v=v, x=x)


def test_a_chain_three_deep_brings_both_rates_to_rest():
    """control -> acceleration -> speed -> height (hover.pug): the projection reaches
    through the speed, which only drift drives, to the acceleration the winch drives;
    both are at rest where the cage is judged."""
    kb, target, chain = chain_of("hover", Goal("level-with", ("C1", "F1")))
    assert chain is not None
    assert dict(chain.rates) == {"a": 0.0, "v": 0.0}
    _fn, rest = rest_function(kb, chain)
    # at rest it is the cage's own core; rising toward the floor, the rest point is higher
    assert rest(a=0.0, h=3.0, v=0.0, y=1.0) == pytest.approx(0.5)
    assert rest(a=0.0, h=3.0, v=0.05, y=1.0) > rest(a=0.0, h=3.0, v=0.0, y=1.0)
    assert rest(a=0.002, h=3.0, v=0.05, y=1.0) > rest(a=0.0, h=3.0, v=0.05, y=1.0)
    # far too fast, the rest point is past the floor
    assert rest(a=0.0, h=3.0, v=0.5, y=1.0) < rest(a=0.0, h=3.0, v=0.05, y=1.0)


@settings(max_examples=100, deadline=None, derandomize=True, database=None)
@given(v=st.floats(-0.1, -0.002), y=st.floats(2.0, 4.0), a=st.floats(0.0, 0.004))
def test_braking_a_fall_harder_raises_the_rest_point(v, y, a):
    """hover.pug, the cage falling toward the floor with its acceleration already up:
    more upward acceleration brakes the fall sooner, so the rest point is higher (the
    phase that brings the acceleration to rest is read as part of the speed's swing,
    chain._signed). Run forward it counted the time at the falling speed against the
    braking, and the cage drifted down past the floor, stuck."""
    kb, _target, chain = chain_of("hover", Goal("level-with", ("C1", "F1")))
    _fn, rest = rest_function(kb, chain)
    far = 50.0  # the floor far above: the core at rest reads the rest height linearly
    assert rest(a=a + 0.0005, h=far, v=v, y=y) > rest(a=a, h=far, v=v, y=y)


def test_the_signed_phase_is_continuous_where_the_rate_is_at_rest():
    kb, _target, chain = chain_of("hover", Goal("level-with", ("C1", "F1")))
    _fn, rest = rest_function(kb, chain)
    at = rest(a=0.0, h=50.0, v=-0.05, y=3.0)
    for da in (1e-7, -1e-7):
        assert rest(a=da, h=50.0, v=-0.05, y=3.0) == pytest.approx(at, abs=1e-3)


@settings(max_examples=100, deadline=None, derandomize=True, database=None)
@given(v=st.floats(0.002, 0.1), y=st.floats(0.0, 3.0), share=st.floats(0.01, 0.9), more=st.floats(0.0, 0.01))
def test_braking_harder_than_it_takes_stops_the_cage_where_it_first_rests(v, y, share, more):
    """hover.pug, the cage rising with its acceleration down: where bringing the
    acceleration to rest would stop the rise and send the cage back down, the level is
    judged where the rise first stops, so the rest point is never below the cage (run
    to the end the speed reversed, and a cage braking gently near its floor looked
    bound to fall back, so the winch eased off and the cage passed the floor by 0.4).
    Braking harder still stops it no higher."""
    kb, _target, chain = chain_of("hover", Goal("level-with", ("C1", "F1")))
    _fn, rest = rest_function(kb, chain)
    far = 50.0  # the floor far above: the core at rest reads the rest height linearly
    here = 1.0 - (far - y) / 4.0  # the core were the cage to stop where it is
    a = share * v  # still rising after the step as things are
    assert rest(a=-a, h=far, v=v, y=y) >= here - 1e-9
    assert rest(a=-a - more, h=far, v=v, y=y) <= rest(a=-a, h=far, v=v, y=y) + 1e-9


def test_the_first_rest_is_continuous_where_the_braking_lands_exactly():
    """Where bringing the acceleration to rest lands the speed exactly at 0, reading
    the phase to its end and to the speed's first rest agree."""
    kb, _target, chain = chain_of("hover", Goal("level-with", ("C1", "F1")))
    _fn, rest = rest_function(kb, chain)
    values = [rest(a=-a / 1000.0, h=50.0, v=0.02, y=1.0) for a in range(1, 60)]
    steps = [abs(b - c) for b, c in zip(values, values[1:], strict=False)]
    assert max(steps) < 20 * (sorted(steps)[len(steps) // 2] + 1e-9)


def test_a_rate_rests_at_the_root_common_to_what_else_its_increment_reads():
    """dryer.pug: drying, (* -0.02 ?m (max 0 (/ (- ?c 20) 10))), stops at 20 degrees
    whatever the damp, so the drum's temperature rests at 20, not at 0."""
    _kb, _target, chain = chain_of("dryer", Goal("laundry-done", "D1"))
    assert chain is not None and dict(chain.rates) == {"c": pytest.approx(20.0)}


def test_a_conjunct_that_grades_the_rate_alone_reads_it_as_it_is():
    """dryer.pug, done = min(dry, not scorched): the scorch band reads the temperature
    and not the damp, so at the rest point it is read at the temperature as it is,
    while the damp is judged where drying stops; heating past 60 then shows."""
    kb, _target, chain = chain_of("dryer", Goal("laundry-done", "D1"))
    _fn, rest = rest_function(kb, chain)
    assert rest(c=50.0, m=5.0) > rest(c=30.0, m=5.0)  # warmer dries more before it cools
    assert rest(c=68.0, m=0.0) < rest(c=60.0, m=0.0)  # scorching counts now
    assert rest(c=68.0, m=0.0) == pytest.approx(0.2)


@settings(max_examples=100, deadline=None, derandomize=True, database=None)
@given(c=st.floats(20.0, 70.0), m=st.floats(0.5, 10.0))
def test_a_level_that_decays_in_proportion_never_rests_past_zero(c, m):
    """Drying takes 0.2 % of the damp per degree over 20 a step: over a long cooling
    the damp decays by that factor each step, so at rest it is between 0 and now (read
    linearly, the damp went below 0 and every heating looked like no gain)."""
    kb, _target, chain = chain_of("dryer", Goal("laundry-done", "D1"))
    _fn, rest = rest_function(kb, chain)
    dry_at_rest = rest(c=min(c, 60.0), m=m)
    assert 1.0 - m / 10.0 - 1e-9 <= dry_at_rest < 1.0  # some damp is left


def test_a_one_sided_goal_three_deep_is_judged_at_rest():
    """jerk.pug: thrust moves only the acceleration, yet the position's rest point
    moves with it, so the skill's promise is read at that horizon."""
    kb, _target, chain = chain_of("jerk", Goal("across", ("S1", "L1")))
    assert chain is not None and dict(chain.rates) == {"a": 0.0, "v": 0.0}
    _fn, rest = rest_function(kb, chain)
    assert rest(a=0.01, p=2.0, v=0.0, x=0.0) > rest(a=0.0, p=2.0, v=0.0, x=0.0)


def test_the_gate_of_a_chain_skill_is_served_one_step_on(tmp_path):
    """A supporting skill's target that is already a chain skill's affordance (it reads
    *parked-rest) is not projected again: projected, coasting looked like it changed
    what the motor affords and the gear was shifted out while the trolley coasted past
    the mark (gearbox.pug overshot by 1.7)."""
    out = tmp_path / "learned.pug"
    assert CliRunner().invoke(main, ["learn", str(DOMAINS / "gearbox.pug"), "-o", str(out), "-q"]).exit_code == 0
    kb = load([DOMAINS / "gearbox.pug", out])
    goal = Goal("affords-motor-plus-to-parked", ("T1", "K1"))
    target = analyse_target(kb, goal)
    assert settle(kb, target, retrieve(kb, target, goal.text()), goal.text()) is None
    parked = analyse_target(kb, Goal("parked", ("T1", "K1")))
    assert settle(kb, parked, retrieve(kb, parked, "parked"), "parked") is not None


def _expr(text: str) -> ast.Expr:
    module = parse_text(f"(function *f () {text})")
    return module.forms[0].body


@pytest.mark.parametrize(
    ("text", "var", "slope", "root"),
    [
        ("(* 0.2 (- (* 100.0 ?l) ?x))", "x", -0.2, None),  # a lag: the root moves with ?l
        ("(* 0.25 ?r (- 1.0 ?o))", "o", None, 1.0),  # a gate behind a gate: stops at 1 for any ?r
        ("(/ (- ?a ?b) 2.0)", "b", -0.5, None),
        ("(* 0.05 (- ?c 500.0))", "c", 0.05, 500.0),
        ("(cond ((> 1.0 0.0) (* 0.5 (- 1.0 ?e))) (t (* 0.5 ?e)))", "e", -0.5, 1.0),
    ],
)
def test_linear_in_is_exact(text, var, slope, root):
    found = linear_in(_expr(text), var, FunctionLibrary({}))
    assert found is not None
    assert (found.slope, found.root) == (
        pytest.approx(slope) if slope is not None else None,
        pytest.approx(root) if root is not None else None,
    )


@pytest.mark.parametrize(
    "text", ["(abs ?x)", "(* ?x ?x)", "(/ 1.0 ?x)", "(max 0.0 ?x)", "(* 0.0 ?x)", "(cond ((> ?x 0.0) ?x) (t 0.0))"]
)
def test_what_is_not_linear_is_refused(text):
    """Sampling at 0, 1, 2 took (abs ?x) for linear with root 0; expanded, it is not."""
    assert linear_in(_expr(text), "x", FunctionLibrary({})) is None


def test_a_root_that_moves_with_the_others_is_no_root():
    found = linear_in(_expr("(- (* ?b ?x) ?a)"), "x", FunctionLibrary({}))
    assert found is not None and found.slope is None and found.root is None


@settings(max_examples=100, deadline=None, derandomize=True, database=None)
@given(
    k=st.floats(-5.0, 5.0).filter(lambda k: abs(k) > 1e-3),
    r=st.floats(-10.0, 10.0),
    g=st.floats(0.1, 3.0),
)
def test_linear_in_finds_any_scaled_root(k, r, g):
    """k x ?g x (?x - r), with the gate ?g another attribute: root r whatever ?g."""
    e = ast.Call("*", (ast.Num(k), ast.Var("g"), ast.Call("-", (ast.Var("x"), ast.Num(r)))))
    found = linear_in(e, "x", FunctionLibrary({}))
    assert found is not None and found.slope is None and found.root == pytest.approx(r, abs=1e-9)
    fixed = linear_in(ast.Call("*", (ast.Num(g), e)), "x", FunctionLibrary({}))
    assert fixed is not None and fixed.root == pytest.approx(r, abs=1e-9)


@pytest.mark.parametrize(
    ("text", "roots"),
    [
        ("(- (clamp (+ ?g 0.1) 0.0 1.0) ?g)", [1.0]),  # raised, the gate stops at its top
        ("(- (clamp (+ ?g -0.1) 0.0 1.0) ?g)", [0.0]),  # let down, at its foot
        ("(- (min 1.0 (max 0.0 (+ ?g 0.2))) ?g)", [1.0]),
        ("(min (- 1.0 ?g) 0.2)", [1.0]),  # a piece vanishes where the whole does
        ("(- (min 3.0 (+ ?g 0.5)) ?g)", [3.0]),
        ("(+ (max ?g 0.0) 0.5)", []),  # the piece ?g + 0.5 vanishes at -0.5, the whole does not
        ("(max 0.1 ?g)", []),  # never 0
    ],
)
def test_a_clamped_increment_stops_where_a_piece_and_the_whole_vanish(text, roots):
    """An increment that clamps itself has no root unclipped (0.1 a cycle for ever): the
    stops are the roots of its pieces at which the whole increment is 0 (sluice-clamp)."""
    from pug.learn.analyse import _piece_roots

    assert _piece_roots(_expr(text), "g", FunctionLibrary({})) == pytest.approx(roots)


def test_pieces_choose_one_argument_of_each_clip():
    from pug import algebra

    found = {str(p) for p in algebra.pieces(_expr("(+ (min ?a 1.0) (max ?b 0.0 2.0))"))}
    assert len(found) == 6
    assert algebra.pieces(_expr("(+ " + " ".join(f"(min ?x{i} 0.0)" for i in range(7)) + ")")) == []


LANDED = Goal("landed", ("D1", "P1"))


def test_two_chains_in_one_target_are_each_judged_on_their_own_part():
    """drone.pug: landed is a sum over two axes, each control -> speed -> coordinate;
    each axis's controls are judged on that axis's part of the core at rest, which
    reads nothing of the other axis (else its skill reads the other axis's distance
    through the braking, and the learner adds supports across the axes)."""
    kb, _target, chain = chain_of("drone", LANDED)
    assert chain is not None and len(chain.parts) == 2
    names = sorted(p.target.functions[-1].name for p in chain.parts)
    assert names == ["*landed-x-rest", "*landed-y-rest"]
    for part in chain.parts:
        fn = part.target.functions[-1]
        axis = {"x", "u"} if "x" in fn.params else {"y", "w"}
        assert set(fn.params) - {"a", "b"} == axis, fn.params
        assert [c.attr for c in part.retrieval.controls()] == (["east"] if "x" in axis else ["north"])


@pytest.mark.parametrize(("domain", "target"), [("drone", "landed"), ("helipad", "set-down")])
def test_two_axes_learn_one_skill_per_axis_and_sign_and_no_cross_support(domain, target, tmp_path):
    """Split (drone) or coupled in one term (helipad's straight-line distance), one
    axis's control is never learned as a support of the other axis's skill: each
    already serves the target itself (`Learner._siblings`). Before, the learner added
    such supports (north for east, ...) and drone ran to its cycle limit."""
    out = tmp_path / "learned.pug"
    r = CliRunner().invoke(main, ["learn", str(DOMAINS / f"{domain}.pug"), "-o", str(out)])
    assert r.exit_code == 0, r.output
    kb = load([out])
    assert set(kb.skills) == {f"{c}-{s}-to-{target}" for c in ("east", "north") for s in ("plus", "minus")}
    # the refusal names each control's reason: its own skill sets one, the other axis serves the target
    assert (
        f"(affords-east-plus-to-{target} ^id (D1 P1)): the processes that change it are driven by east, already set "
        "by the skill this goal serves; and by north, which already serves that skill's target on a chain of its own"
    ) in r.output.replace("(H1 P1)", "(D1 P1)")


def test_a_term_reading_two_chains_keeps_one_rest_function():
    _kb, _target, chain = chain_of("helipad", Goal("set-down", ("H1", "P1")))
    assert chain is not None and chain.several and not chain.parts


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("(- 1.0 (/ (+ (abs ?x) (* 5.0 (abs ?u))) 4.0))", [(1.0, "1.0"), (-0.25, "(abs ?x)"), (-1.25, "(abs ?u)")]),
        ("(+ ?a (- ?b ?c))", [(1.0, "?a"), (1.0, "?b"), (-1.0, "?c")]),
        ("(* ?a ?b)", [(1.0, "(* ?a ?b)")]),
    ],
)
def test_terms_read_a_core_as_a_sum(text, expected):
    got = algebra.terms(_expr(text))
    assert got == [(pytest.approx(c), _expr(t)) for c, t in expected]
