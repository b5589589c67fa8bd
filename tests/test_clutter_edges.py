"""Contact and the world's edges (issue 13, on 8a744f5: clutter seed 345 touched an
obstacle; approach 15 and clutter 451, 456, 587, 785 stopped at an edge).

Mental simulation sees a contact one step ahead, so the motion planner never commands
one: a plan whose one-step prediction holds a harm fully true that is not now gives way
to a fallback (`MotionPlanner._veto`). rover2d perceives the four edges as `edge`
entities and the rover kb predicts and values them (move-wrt-edge, turn-wrt-edge,
robot-hitting-edge, robot-beyond-edge), so plans keep off the edges as off obstacles
instead of pushing into one the knowledge could not see.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_clutter_contacts import _world

from pug.beliefs import BeliefState
from pug.session import bundled, make_session
from pug.state import StateProcessor, apply_increments, with_controls
from pug.sweep import Spec, run_instance
from pug.syntax.loader import load
from pug.worlds import Rover2D
from pug.worlds.rover2d import edge_percept, wrap180

KB = load([bundled("kb/rover.pug")])
PROCESSOR = StateProcessor(KB)
CLUTTER = str(bundled("scenarios/families/clutter.pug"))
APPROACH = str(bundled("scenarios/families/approach.pug"))


def _edges(world: Rover2D) -> dict[str, dict]:
    return {e["id"]: e for e in world.perceive()["edge"]}


def test_the_robot_perceives_each_edge_near_it_by_distance_and_the_angle_out_through_it():
    edges = _edges(_world(1.2, 9.0, 30.0))
    assert {k: round(e["distance"], 9) for k, e in edges.items()} == {
        "west": 1.2,
        "north": 1.0,
    }  # east, south: beyond 1.5
    # heading 30: the way out north lies 60 to the left (negative), west 150 to the left
    assert edges["north"]["angle"] == pytest.approx(-60.0)
    assert edges["west"]["angle"] == pytest.approx(-150.0)
    assert _edges(_world(5.0, 5.0, 0.0)) == {}  # in the middle, no edge in sight
    east = _edges(_world(9.0, 5.0, 30.0))["east"]
    assert east["distance"] == pytest.approx(1.0) and east["angle"] == pytest.approx(30.0)


@settings(max_examples=150, deadline=None)
@given(
    x=st.one_of(st.floats(0.3, 1.6), st.floats(8.4, 9.7)),  # an edge in sight, or two
    y=st.floats(0.3, 9.7),
    heading=st.floats(-180.0, 180.0),
    move=st.floats(-0.1, 0.1),
    turn=st.floats(-5.0, 5.0),
)
def test_the_processes_predict_every_edge_after_one_step(x, y, heading, move, turn):
    """Away from the edges (a move of 0.1 cannot reach one), each edge's distance and
    angle after a rover2d step are what the kb's processes predict."""
    world = _world(x, y, heading)
    controls = {("R1", "move-rate"): move, ("R1", "turn-rate"): turn}
    now = with_controls(world.perceive(), controls, KB.control_attrs())
    predicted = apply_increments(now, PROCESSOR.predict(BeliefState(now)))
    world.act(controls)
    world.step()
    for e in predicted["edge"]:  # those in sight before the step, wherever they are after it
        actual = edge_percept(world.robots[0], e["id"])
        assert e["distance"] == pytest.approx(actual["distance"], abs=1e-9)
        assert wrap180(e["angle"] - actual["angle"]) == pytest.approx(0.0, abs=1e-7)


def test_heading_into_an_edge_close_by_is_harm_and_along_it_is_not():
    state = PROCESSOR.inference.infer(_world(5.0, 9.8, 80.0).perceive())
    assert state.veracity("robot-hitting-edge", ("R1", "north")) > 0.0
    along = PROCESSOR.inference.infer(_world(5.0, 9.8, 0.0).perceive())
    assert along.veracity("robot-hitting-edge", ("R1", "north")) == 0.0
    assert along.veracity("robot-beyond-edge", ("R1", "north")) == 0.0


SCENARIO = """(include "{kb}")
(scenario veto
  :world rover2d
  :entities ((robot ^id R1 ^x 5.0 ^y 5.0 ^heading 0.0 ^radius 0.15 ^fuel 50.0)
             (object ^id B1 ^type obstacle ^x 5.46 ^y 5.0 ^radius 0.3)
             (object ^id T ^type target ^x 8.0 ^y 5.0 ^radius 0.4))
  :goals ((robot-at ^id (R1 T))))
"""


def test_a_plan_predicted_to_make_contact_next_step_is_never_commanded(tmp_path):
    """0.01 from an obstacle dead ahead, the approach's first step (0.024) would touch
    it: whatever the search makes of the hand skills, the plan commanded is one whose
    one-step prediction touches nothing, and the world reports no collision."""
    path = tmp_path / "veto.pug"
    path.write_text(SCENARIO.format(kb=bundled("kb/rover.pug")), encoding="utf-8")
    session = make_session(path, [bundled("kb/rover-skills.pug")], learn=False)
    agent = session.agent
    for _ in range(30):
        if agent.step().done:
            break
        truth = agent.world.truth()
        gap = math.hypot(truth["B1"]["x"] - truth["R1"]["x"], truth["B1"]["y"] - truth["R1"]["y"]) - 0.45
        assert gap > 0.0 and not agent.world.contacts, (agent.cycle, gap)


@pytest.mark.slow
def test_contact_chosen_as_the_least_bad_is_vetoed():
    """Clutter 345: at cycle 228 every candidate predicted penetration within two steps
    and the chosen one touched B5 at 229."""
    row = run_instance(Spec(CLUTTER, seed=345), 0)
    assert row["collisions"] == 0, row


@pytest.mark.slow
@pytest.mark.parametrize(("family", "seed"), [(APPROACH, 15), (CLUTTER, 451), (CLUTTER, 456), (CLUTTER, 785)])
def test_a_robot_at_the_edge_turns_off_it_and_reaches_the_goal(family, seed):
    """Each stopped at an edge with its heading a few degrees into it (the world cuts
    the move short there, and the knowledge had no edges to predict it)."""
    row = run_instance(Spec(family, seed=seed), 0)
    assert row["achieved"] and row["collisions"] == 0, row
