"""Detours (issue 13, the corridor's wall): the rover kb's gap concepts, and the motion
planner pursuing an open gap the robot fits through when the goal's progress is
blocked, then the goal again (docs/semantics.md §5.4, "A detour through a gap")."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from layouts import at_first_search, make_searches_fail, min_clearance, run_learning

from pug.beliefs import Inference
from pug.session import bundled
from pug.state import Goal, Intention
from pug.syntax.loader import load

KB = load([bundled("kb/rover.pug")])
INFERENCE = Inference(KB)
ROBOT = {"id": "R1", "radius": 0.15, "fuel": 10.0, "move-rate": 0.0, "turn-rate": 0.0}


def seen(posts: dict[str, tuple[float, float]], radius: float = 0.3):
    """Beliefs with the robot at the origin facing +x and posts at world (x, y): the
    percepts' angle is positive to the robot's right (-y)."""
    objects = [
        {
            "id": name,
            "type": "obstacle",
            "distance": math.hypot(x, y),
            "angle": -math.degrees(math.atan2(y, x)),
            "radius": radius,
        }
        for name, (x, y) in posts.items()
    ]
    return INFERENCE.infer({"robot": [dict(ROBOT)], "object": objects})


@settings(max_examples=60, deadline=None)
@given(gap=st.floats(0.1, 1.5), x=st.floats(1.0, 4.0), y=st.floats(-2.0, 2.0))
def test_a_gap_fits_only_the_robot_and_its_margin_on_both_sides(gap, x, y):
    """Two posts (radius 0.3) with `gap` between their surfaces: the robot (0.3 across)
    keeping 0.1 each side needs 0.5; a gap that fits grades the distance to its
    midpoint, the same whichever post is named first."""
    half = 0.3 + gap / 2
    state = seen({"A": (x, y - half), "B": (x, y + half)})
    v = state.veracity("robot-in-gap", ("R1", "A", "B"))
    assert v == state.veracity("robot-in-gap", ("R1", "B", "A"))
    if gap < 0.5 - 1e-6:
        assert v == 0.0
    elif gap > 0.5 + 1e-6:
        m = math.hypot(x, y)
        assert v == pytest.approx(0.05 * (12.0 - m) if m > 1.0 else 1.0 - 0.5 * (m - 0.1), abs=1e-9)


def test_a_post_between_two_others_blocks_their_gap():
    """Posts in a row 0.02 apart (a wall): the gap between the first and third holds
    the second, and so does every wider pair's; only the opening is open."""
    wall = {f"P{i}": (2.0, -2.0 + 0.62 * i) for i in range(4)}
    wall |= {f"Q{i}": (2.0, 0.62 * 3 - 2.0 + 0.6 + 0.8 + 0.62 * i) for i in range(3)}  # an opening 0.8 wide
    state = seen(wall)
    open_ = {b.id for b in state.beliefs["robot-in-gap"].values() if b.veracity > 0}
    assert ("R1", "P3", "Q0") in open_
    assert ("R1", "P0", "P2") not in open_ and ("R1", "P1", "P3") not in open_
    assert state.veracity("gap-blocked", ("P0", "P2")) == 1.0
    # every open gap has its midpoint in the opening
    for _r, a, b in open_:
        mid = (wall[a][1] + wall[b][1]) / 2
        assert wall["P3"][1] + 0.3 < mid < wall["Q0"][1] - 0.3


def test_a_detour_is_a_concept_with_neither_value_nor_role_and_is_never_retaken():
    """robot-at has a motive, in-collision-cone is a condition, gap-blocked a condition of
    robot-in-gap: the one candidate is robot-in-gap, the nearest open gap first, and one
    tried is not chosen again."""
    agent, planner, _state, trees = at_first_search()
    state = agent.inference.infer(agent.world.perceive())
    goals = [t.goal for t in trees]
    first = planner._choose_detour(goals, state)
    assert first is not None and first.predicate == "robot-in-gap" and first.id[0] == "R1"
    nearest = max(b.veracity for b in state.beliefs["robot-in-gap"].values() if b.veracity < agent.threshold)
    assert first.veracity(state) == nearest
    planner.tried.add(first)
    assert planner._choose_detour(goals, state) not in (None, first)


def test_blocked_progress_takes_a_detour_and_a_rebuild_keeps_it(monkeypatch):
    """Two horizons planned in a world that goes nowhere while searches run (the same
    state again and again, as at a wall's face) block the goal, and failed searches
    alone do not: the planner plans for the nearest open gap instead (here its skill
    cannot be learned: hand skills only, so it is tried and dropped at once, and the
    goal's own plan runs); a rebuild of the planners after learning keeps a detour."""
    from pug import motion

    agent, planner, state, trees = at_first_search()
    make_searches_fail(monkeypatch, planner)
    chosen = []
    choose = planner._choose_detour
    monkeypatch.setattr(planner, "_choose_detour", lambda *a: chosen.append(choose(*a)) or chosen[-1])
    planner._window.clear()  # only this state planned again and again
    for _ in range(motion.BLOCKED_HORIZONS * planner.simulator.horizon + 1):
        planner.plan(trees, state)
    assert not chosen  # the window is not yet full: many failed searches, no detour
    planner.plan(trees, state)
    assert chosen and chosen[0].predicate == "robot-in-gap"
    assert chosen[0] in planner.tried and planner.detour is None  # no skill serves it
    planner.detour = Goal("robot-in-gap", chosen[0].id)
    agent._compile()
    assert agent.motion is not planner
    assert agent.motion.detour == planner.detour and chosen[0] in agent.motion.tried


# Corridor seed 3 (`pug sweep corridor --n 1 --seed 3`): the target behind a wall of
# posts, the opening at y = 4.32..5.13 far from the line to the target. On main before
# detours the robot reaches the wall's face near L1-L2 by cycle 80 and dithers there
# to past cycle 1,200 (the approach, the avoidance turns and the margin taking turns:
# every way round lowers robot-at at the horizon). With the detour it goes along the
# face to the opening, through it, and on to the target.
CORRIDOR_3 = """(include "{rover}")

(scenario corridor-3
  :world rover2d
  :entities ((robot ^id R1
                    ^x 1.60392
                    ^y 5.880042
                    ^heading -13.319753
                    ^radius 0.15
                    ^fuel 50.0)
             (object ^id T ^type target ^x 8.065529 ^y 1.592176 ^radius 0.4)
             (object ^id L1 ^type obstacle ^x 4.475929 ^y 0.3 ^radius 0.3)
             (object ^id L2 ^type obstacle ^x 4.475929 ^y 0.92 ^radius 0.3)
             (object ^id L3 ^type obstacle ^x 4.475929 ^y 1.54 ^radius 0.3)
             (object ^id L4 ^type obstacle ^x 4.475929 ^y 2.16 ^radius 0.3)
             (object ^id L5 ^type obstacle ^x 4.475929 ^y 2.78 ^radius 0.3)
             (object ^id L6 ^type obstacle ^x 4.475929 ^y 3.4 ^radius 0.3)
             (object ^id L7 ^type obstacle ^x 4.475929 ^y 4.02 ^radius 0.3)
             (object ^id U1 ^type obstacle ^x 4.475929 ^y 5.430987 ^radius 0.3)
             (object ^id U2 ^type obstacle ^x 4.475929 ^y 6.050987 ^radius 0.3)
             (object ^id U3 ^type obstacle ^x 4.475929 ^y 6.670987 ^radius 0.3)
             (object ^id U4 ^type obstacle ^x 4.475929 ^y 7.290987 ^radius 0.3)
             (object ^id U5 ^type obstacle ^x 4.475929 ^y 7.910987 ^radius 0.3)
             (object ^id U6 ^type obstacle ^x 4.475929 ^y 8.530987 ^radius 0.3)
             (object ^id U7 ^type obstacle ^x 4.475929 ^y 9.150987 ^radius 0.3)
             (object ^id U8 ^type obstacle ^x 4.475929 ^y 9.7 ^radius 0.3))
  :goals ((robot-at ^id (R1 T)))
  :max-cycles 2500)
"""


@pytest.mark.slow
def test_a_robot_stuck_at_a_walls_face_goes_through_its_opening_to_the_target(tmp_path):
    result, trace, records = run_learning(CORRIDOR_3, tmp_path, "corridor-3")
    assert result.achieved and result.collisions == 0
    assert min_clearance(trace) > 0.05
    learned = [r["goal"] for r in records if r["type"] == "learned" and r["kind"] == "skill"]
    assert any("robot-in-gap" in g for g in learned)
    # it passed the wall (x = 4.476) through the opening
    xs = [(r["entities"]["R1"]["x"], r["entities"]["R1"]["y"]) for r in records if r["type"] == "cycle"]
    crossing = next(y for x, y in xs if x > 4.476)
    assert 4.32 < crossing < 5.13


def test_controls_that_cancel_block_progress_before_the_stop_rule_ends_the_run(monkeypatch):
    """A plan whose controls cancel (nothing else acting) for CANCEL_BLOCKS cycles in a
    row blocks progress at once: a detour is chosen before the stop rule's CANCEL_CYCLES
    end the run, long before the two-horizon window would fill (clutter seed 594 ended
    'controls cancel' with a detour in reach)."""
    from pug import motion, stops

    agent, planner, state, trees = at_first_search()
    monkeypatch.setattr(planner, "_still_valid", lambda *args: [])
    key = ("R1", "move-rate")
    monkeypatch.setattr(planner, "_cancels", lambda intentions, _s, _a=None: {key: [(i, 0.1) for i in intentions]})
    chosen = []
    choose = planner._choose_detour
    monkeypatch.setattr(planner, "_choose_detour", lambda *a: chosen.append(choose(*a)) or chosen[-1])
    planner._restart()
    for _ in range(motion.CANCEL_BLOCKS):
        planner.plan(trees, state)
    assert not chosen
    planner.plan(trees, state)
    assert chosen and chosen[0].predicate == "robot-in-gap"
    assert motion.CANCEL_BLOCKS + 1 < stops.CANCEL_CYCLES
    assert len(planner._window) < planner._window.maxlen  # the window alone would not have


def test_a_detour_that_cancels_gives_way_and_the_trace_says_which_side():
    """A detour abandoned while its move and a margin's move-away cancel: the `side`
    told keeps the margin's intention over the detour's (clutter seed 594's pair)."""
    _agent, planner, _state, _trees = at_first_search()
    told = []
    planner.on_side = told.append
    gap = Goal("robot-in-gap", ("R1", "B5", "B6"))
    mine = Intention("move-plus-to-robot-in-gap", ("R1", "B5", "B6"), (), gap)
    margin = Intention(
        "move-minus-to-not-robot-too-close", ("R1", "B6"), (), Goal("robot-too-close", ("R1", "B6"), True)
    )
    planner._serving = frozenset({mine})
    planner._cancel_parts = {("R1", "move-rate"): [(mine, 0.047), (margin, -0.047)]}
    planner._give_way()
    assert [s.record()["text"] for s in told] == [
        "R1 ^move-rate: (move-minus-to-not-robot-too-close R1 B6) over (move-plus-to-robot-in-gap R1 B5 B6)"
    ]
