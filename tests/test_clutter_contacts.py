"""The contacts and cancels of clutter at N = 1,000 (issue 13, e0fa9bd: seeds 303, 437
and 582 touched an obstacle, 671 and 726 stopped with controls cancelling).

The three contacts were not predicted: the robot was sliding along the world's edge,
which the rover knowledge has no process for, so mental simulation moved it along its
heading, away from the edge, while the world slid it sideways into an obstacle beside
the edge. rover2d now cuts a move short where the robot meets the edge, on the line of
its heading: every position the world can reach is one the knowledge predicts or a
point short of it on the same line, so simulation sees every contact there is to see.

The cancel of 726 was a plan that simulation rated harmless and (barely) progressing:
the approach pushing into a collision cone that a maintenance skill backs out of,
summed, creeps toward the point where they balance. The motion planner now judges a
plan whose controls cancel that way as going nowhere, like a stall, and takes a side
(docs/semantics.md §5.4).
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pug.session import bundled
from pug.sweep import Spec, run_instance
from pug.syntax import ast
from pug.worlds import Rover2D

CLUTTER = str(bundled("scenarios/families/clutter.pug"))


def _world(x: float, y: float, heading: float) -> Rover2D:
    slots = {"id": "R1", "x": x, "y": y, "heading": heading, "radius": 0.15, "fuel": 50.0}
    robot = ast.Pattern(
        "robot", tuple(ast.Slot(k, ast.Sym(v) if isinstance(v, str) else ast.Num(v)) for k, v in slots.items())
    )
    return Rover2D(ast.Scenario("edge", "rover2d", (robot,)))


# near an edge as often as anywhere else: a move of 0.1 reaches an edge only from there
COORD = st.one_of(st.floats(0.15, 0.3), st.floats(0.15, 9.85), st.floats(9.7, 9.85))


@given(x=COORD, y=COORD, heading=st.floats(-180.0, 180.0), move=st.floats(-0.1, 0.1))
def test_a_move_ends_on_the_line_of_its_heading_even_at_the_edge(x, y, heading, move):
    world = _world(x, y, heading)
    world.act({("R1", "move-rate"): move})
    world.step()
    now = world.truth()["R1"]
    dx, dy = now["x"] - x, now["y"] - y
    h = math.radians(heading)
    assert abs(dy * math.cos(h) - dx * math.sin(h)) <= 1e-9  # no sideways part: never a slide
    along = dx * math.cos(h) + dy * math.sin(h)
    if move != 0.0:
        assert -1e-9 <= along / move <= 1.0 + 1e-9  # the predicted move, or a part of it
    assert 0.15 - 1e-9 <= now["x"] <= 9.85 + 1e-9 and 0.15 - 1e-9 <= now["y"] <= 9.85 + 1e-9
    assert now["fuel"] == pytest.approx(50.0 - abs(along))  # only the distance travelled


def test_a_robot_at_the_edge_is_held_there_and_can_turn_away():
    world = _world(5.0, 9.85, 30.0)  # against the top edge, heading up and to the right
    world.act({("R1", "move-rate"): 0.1, ("R1", "turn-rate"): 5.0})
    world.step()
    held = world.truth()["R1"]
    assert (held["x"], held["y"]) == (5.0, 9.85)  # it used to slide 0.087 to the right
    for _ in range(7):  # turned right to heading 0, then below: it leaves the edge
        world.step()
    gone = world.truth()["R1"]
    assert gone["heading"] < 0.0 and gone["y"] < 9.85 and gone["x"] > 5.0


@pytest.mark.slow
@pytest.mark.parametrize("seed", [303, 582])
def test_no_contact_beside_the_world_edge(seed):
    """Each slid along an edge into an obstacle beside it on e0fa9bd (303 twice, like
    437, left out here for its 212 CPU s); held at the edge instead, and with the edges
    now known (test_clutter_edges.py), they never touch, and the veto of a deeper breach
    keeps them at the margin's half, 0.05, or farther (582 reaches the goal 0.050015
    from B1; 303 still ends stuck, 0.0501 clear: docs/sweeps.md)."""
    row = run_instance(Spec(CLUTTER, seed=seed), 0)
    assert row["collisions"] == 0, row
    assert row["min_clearance"] >= 0.05 - 1e-6, row


@pytest.mark.slow
def test_an_approach_and_a_maintenance_skill_that_cancel_give_way():
    """726: move-plus-to-robot-at against move-minus-to-not-in-collision-cone (B4),
    balanced on ^move-rate from cycle 38 until the stop. (671, the approach against the
    margin's backing 0.047 from B1, still stops so: docs/sweeps.md.)"""
    row = run_instance(Spec(CLUTTER, seed=726), 0)
    assert row["achieved"], row
    assert row["collisions"] == 0
