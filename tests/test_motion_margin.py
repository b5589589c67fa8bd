"""Recovering inside the margin (issue 13, clutter seeds 582 and 587 on 5bb98db).

A robot that has come within the margin of an obstacle (less than 0.1 between the
surfaces) with its target behind it was left there by plans that cancel, and every plan
that stays costs the margin's motive for the whole horizon; the search then took a plan
that cut through the margin to 0.001-0.003 from the surface to leave it sooner. The veto
now refuses a step that makes a harm at least half true (0.05 from the surface) truer
than it is now, as it refuses contact (docs/semantics.md §5.4, "No commanded contact").
And a detour is a place: the gap between B1 and B2 is the gap between B2 and B1, so
one tried is not taken again under the other order (582 tried the same gap twice).
A goal whose own intention waits on a supporting turn keeps that turn in every search
candidate: the empty plan is not a plan (303 stood still to "no intention runs").
"""

from __future__ import annotations

import math

from layouts import at_first_search

from pug.session import bundled, make_session
from pug.state import Goal

SCENE = """(include "{kb}")
(scenario scene
  :world rover2d
  :entities ((robot ^id R1 ^x 5.0 ^y 5.0 ^heading {heading} ^radius 0.15 ^fuel 50.0)
             (object ^id B1 ^type obstacle ^x {bx} ^y {by} ^radius 0.3)
             (object ^id T ^type target ^x 8.0 ^y {ty} ^radius 0.4))
  :goals ((robot-at ^id (R1 T)))
  :max-cycles 1000)
"""


def _scene(folder, **where):
    path = folder / "scene.pug"
    path.write_text(SCENE.format(kb=bundled("kb/rover.pug"), **where), encoding="utf-8")
    return path


def test_a_robot_inside_the_margin_never_goes_deeper_than_half_of_it(tmp_path):
    """0.08 from an obstacle dead ahead, its target beyond it: the hand skills' plans
    pressed on to 0.0004 from the surface; the commanded steps now keep 0.05."""
    path = _scene(tmp_path, heading=0.0, bx=5.53, by=5.0, ty=5.6)
    agent = make_session(path, [bundled("kb/rover-skills.pug")], learn=False).agent
    closest = math.inf
    for _ in range(100):
        if agent.step().done:
            break
        t = agent.world.truth()
        closest = min(closest, math.hypot(t["B1"]["x"] - t["R1"]["x"], t["B1"]["y"] - t["R1"]["y"]) - 0.45)
    assert closest > 0.0499, closest


def test_a_detour_tried_in_one_order_is_not_taken_in_the_other():
    """robot-in-gap ^id (R1 A B) and (R1 B A) are one gap: trying one tries both."""
    agent, planner, _state, trees = at_first_search()
    state = agent.inference.infer(agent.world.perceive())
    goals = [t.goal for t in trees]
    first = planner._choose_detour(goals, state)
    r, a, b = first.id
    planner.tried.add(Goal(first.predicate, (r, b, a)))
    second = planner._choose_detour(goals, state)
    assert second is not None and set(second.id[1:]) != {a, b}


def test_a_turn_that_the_approach_waits_on_is_never_dropped_for_standing_still(tmp_path):
    """Clutter 303: the target behind, a post 0.099 away 20 degrees off the way to it.
    The approach waits on its supporting turn, and the turn sweeps the post into the
    cone, so the search's best plan was the empty one (only the margin's sliver of harm):
    'stuck: no intention runs' after 25 cycles. The turn leads the goal and is kept."""
    path = _scene(tmp_path, heading=180.0, bx=5.516, by=4.8122, ty=5.0)
    agent = make_session(path, [], learn=True).agent
    result = agent.run()
    assert result.achieved and result.collisions == 0, result.reason
