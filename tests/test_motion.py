"""Motion planning in clutter (issue 13): the rover kb's margin and rear cone, and the
motion planner taking one side of a control its candidate intentions pull both ways."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from layouts import at_first_search, min_clearance, run_learning

from pug.beliefs import Inference
from pug.learn import Learner
from pug.motion import MotionPlanner
from pug.session import bundled
from pug.state import Goal
from pug.syntax.loader import load

KB = load([bundled("kb/rover.pug")])
INFERENCE = Inference(KB)


def state(distance: float, angle: float, move: float = 0.0, radius: float = 0.3):
    return INFERENCE.infer(
        {
            "robot": [{"id": "R1", "radius": 0.15, "fuel": 10.0, "move-rate": move, "turn-rate": 0.0}],
            "object": [{"id": "B1", "type": "obstacle", "distance": distance, "angle": angle, "radius": radius}],
        }
    )


@settings(max_examples=100, deadline=None)
@given(gap=st.floats(0.0, 0.3), angle=st.floats(-180.0, 180.0), move=st.floats(-0.1, 0.1))
def test_too_close_is_graded_by_the_gap_alone(gap, angle, move):
    """Direction-free: the same veracity whatever the angle or the motion, 1 at contact,
    0 from 0.1 on, linear between."""
    v = state(0.45 + gap, angle, move).veracity("robot-too-close", ("R1", "B1"))
    assert v == pytest.approx(max(0.0, (0.1 - gap) / 0.1), abs=1e-9)


def test_the_rear_cone_sees_behind_and_backing_into_needs_backward_motion():
    behind = state(0.5, 175.0, move=-0.05)
    assert behind.veracity("in-rear-collision-cone", ("R1", "B1")) > 0.9
    assert behind.veracity("in-collision-cone", ("R1", "B1")) == 0.0  # the forward cone cannot see it
    assert behind.veracity("robot-backing-into", ("R1", "B1")) == pytest.approx(0.5)
    assert state(0.5, 175.0, move=0.05).veracity("robot-backing-into", ("R1", "B1")) == 0.0
    ahead = state(0.5, 5.0, move=-0.05)
    assert ahead.veracity("in-rear-collision-cone", ("R1", "B1")) == 0.0


@pytest.mark.parametrize(("angle", "sign"), [(170.0, "+"), (-170.0, "-"), (150.0, "+"), (-155.0, "-")])
def test_the_learner_turns_an_obstacle_off_the_tail_the_right_way(angle, sign):
    """An obstacle behind and to the right (angle near +180) leaves the rear cone by a
    right turn, which moves it further round (a' = a - t): the rear cone's angle is
    periodic, so the learner's range of angles wider than one turn does not skew it."""
    kb = load([bundled("kb/rover.pug")])
    goal = Goal("in-rear-collision-cone", ("R1", "B1"), True)
    forms = Learner(kb).acquire(goal, state(1.0, angle, move=-0.05), frozenset())
    turns = [s for s, _c, _f in forms if s.control[0].get("turn-rate") is not None]
    assert [t.control[0].get("turn-rate").name for t in turns] == [sign]


def test_the_margin_costs_far_less_than_a_collision():
    """Inside the margin a belief is valued below zero (so plans keep clear), but a
    pass at 0.05 costs a tenth of what a collision in the cone does."""
    near = {b.predicate: b.utility for b in state(0.5, 0.0).all()}
    assert near["robot-too-close"] < 0.0
    assert near["robot-colliding"] <= 10 * near["robot-too-close"]


# ---------------------------------------------------------------- one side of a control


def planner_with(signs: dict[str, dict[tuple, float]]) -> MotionPlanner:
    """A motion planner whose intentions are names with the given control signs."""
    planner = MotionPlanner.__new__(MotionPlanner)
    planner._signs = lambda i: signs[i]  # the only thing _with_group asks of the kb
    return planner


MOVE, TURN = ("R1", "move-rate"), ("R1", "turn-rate")


def test_a_group_opposing_a_supporting_intention_may_replace_it_with_what_supports_it():
    planner = planner_with(
        {
            "root": {MOVE: 1.0},
            "turn-for-root": {TURN: -1.0},
            "move-for-turn": {MOVE: 1.0},  # supports turn-for-root
            "avoid-turn": {TURN: 1.0},
            "avoid-move": {MOVE: 1.0},
        }
    )
    current = ["root", "turn-for-root", "move-for-turn"]
    support = {"turn-for-root": {"move-for-turn"}}
    out = planner._with_group(current, ["avoid-turn", "avoid-move"], {"root"}, support)
    sets = {tuple(c): sides for c, sides in out}
    # the group's side: the opposing turn goes with the move that supported it
    assert ("root", "avoid-turn", "avoid-move") in sets
    assert sets[("root", "avoid-turn", "avoid-move")] == ((TURN, ("avoid-turn",), ("turn-for-root",)),)
    # the current side: the group comes without its opposing turn
    assert sets[("root", "turn-for-root", "move-for-turn", "avoid-move")] == (
        (TURN, ("turn-for-root",), ("avoid-turn",)),
    )


def test_the_task_plans_own_intention_is_never_over_ruled():
    planner = planner_with(
        {"root": {MOVE: 1.0}, "back-off": {MOVE: -1.0}, "turn-for-back": {TURN: 1.0}, "avoid-turn": {TURN: 1.0}}
    )
    group = ["back-off", "turn-for-back", "avoid-turn"]
    out = planner._with_group(["root"], group, {"root"}, {"back-off": {"turn-for-back"}})
    assert all("root" in c for c, _s in out)
    sides = {tuple(c): s for c, s in out}
    # the root's side: the opposing move goes, and the turn that only served it too
    assert sides[("root", "avoid-turn")] == ((MOVE, ("root",), ("back-off",)),)
    assert ("root", "back-off", "turn-for-back", "avoid-turn") in sides  # the plain sum, judged too


# ---------------------------------------------------------------- runs


REAR = """
(include "{rover}")
(scenario back-into
  :world rover2d
  :entities ((robot ^id R1 ^x 5.0 ^y 5.0 ^heading 0.0 ^radius 0.15 ^fuel 50.0)
             (object ^id B1 ^type obstacle ^x 3.4 ^y 5.1 ^radius 0.3)
             (object ^id T ^type target ^x 1.5 ^y 5.0 ^radius 0.4))
  :goals ((robot-at ^id (R1 T)))
  :max-cycles 1500)
"""


def test_a_robot_with_a_target_behind_an_obstacle_behind_it_turns_and_passes_forward(tmp_path):
    """The target lies behind the robot, past an obstacle. Moving either way is as good
    for the target, but only backing can end in robot-backing-into (a harm that reads
    ^move-rate), so the learner takes move-rate +, the robot turns to face the target
    (its affordance's support) and passes the obstacle going forward, never touching it
    (tests/test_clutter.py)."""
    result, trace, records = run_learning(REAR, tmp_path, "back-into")
    assert result.achieved and result.collisions == 0
    assert min_clearance(trace) > 0.05
    skills = [r["name"] for r in records if r["type"] == "learned" and r["kind"] == "skill"]
    assert not any(name.startswith("move-minus") for name in skills)
    assert min(r["controls"].get("R1", {}).get("move-rate", 0.0) for r in records if r["type"] == "cycle") >= 0.0


THREAD = """
(include "{rover}")
(scenario thread
  :world rover2d
  :entities ((robot ^id R1 ^x 1.033038 ^y 5.792207 ^heading -14.032573 ^radius 0.15 ^fuel 50.0)
             (object ^id T ^type target ^x 8.487962 ^y 4.834477 ^radius 0.4)
             (object ^id B1 ^type obstacle ^x 4.16793 ^y 5.40182 ^radius 0.257175)
             (object ^id B2 ^type obstacle ^x 6.403946 ^y 4.373098 ^radius 0.314865)
             (object ^id B3 ^type obstacle ^x 5.914421 ^y 6.019061 ^radius 0.211946)
             (object ^id B4 ^type obstacle ^x 2.942721 ^y 4.877915 ^radius 0.236769)
             (object ^id B5 ^type obstacle ^x 2.942002 ^y 6.344476 ^radius 0.351037))
  :goals ((robot-at ^id (R1 T)))
  :max-cycles 1500)
"""


def test_a_danger_first_predicted_ahead_is_prepared_for_before_it_is_near(tmp_path):
    """Obstacles sweep seed 966: the robot threads between B4 and B5, drifting toward B4.
    The margin (robot-too-close) is met now and is predicted broken only some steps
    ahead, so its maintenance subgoal is expanded in that predicted state: its skill
    is learned while the robot is still clear of every obstacle's margin, and the robot
    passes without touching (it touched B4 when the skill was learned only once the
    margin was broken, one cycle too late)."""
    result, trace, records = run_learning(THREAD, tmp_path, "thread")
    assert result.achieved and result.collisions == 0
    assert min_clearance(trace) > 0.05
    margin = [r["cycle"] for r in records if r["type"] == "learned" and "robot-too-close" in r["goal"]]
    assert margin
    gaps = {}
    for r in records:
        if r["type"] == "cycle":
            robot = r["entities"]["R1"]
            gaps[r["cycle"]] = min(
                math.hypot(robot["x"] - o["x"], robot["y"] - o["y"]) - robot["radius"] - o["radius"]
                for o in r["entities"].values()
                if o.get("type") == "obstacle"
            )
    assert gaps[min(margin)] > 0.1  # learned before the margin was entered


def test_backing_off_never_keeps_a_plan_predicted_to_make_contact():
    """While searches keep failing the planner keeps the last one's best plan for a few
    cycles without searching, but not once that plan is predicted to hit something:
    then it searches again (obstacles seed 966 once kept such a plan into B4)."""
    agent, planner, state, trees = at_first_search()
    base = list(dict.fromkeys(i for t in trees for i in t.executing()))
    assert planner._contact(planner.simulator.rollout(state, base, agent.goals, agent.threshold))
    searched = []
    search = planner.search
    planner.search = lambda *args: searched.append(1) or search(*args)
    planner._still_valid = lambda *args: []
    planner._skip, planner._searched_base = 4, base
    planner.committed = base  # backing off with a plan that drives into O1
    planner.plan(trees, state)
    assert searched == [1]
    safe = planner.committed
    assert not planner._contact(planner.simulator.rollout(state, safe, agent.goals, agent.threshold))
    planner._skip, planner._searched_base = 4, base
    planner.plan(trees, state)  # a plan at worst a near miss is kept while backing off
    assert searched == [1] and planner.committed == safe


WOBBLE = """(include "{dial}")

(skill (wobble ?d)
  :elements ((dial ^id ?d))
  :control ((dial ^id ?d ^twist 0.5) (dial ^id ?d ^twist -0.4))
  :target (dial-set ^id ?d))
"""


def test_one_intention_pulling_one_control_both_ways_is_seen_to_cancel(tmp_path):
    """Two :control patterns of one skill on the same attribute, opposite ways: the
    motion planner's cancel test sees them as it sees two intentions' pulls."""
    from pathlib import Path

    from pug.session import make_session

    dial = Path(__file__).parent / "domains" / "dial.pug"
    kb = tmp_path / "wobble.pug"
    kb.write_text(WOBBLE.format(dial=dial.as_posix()))
    agent = make_session(dial, [kb], learn=False).agent
    agent.step()
    parts = agent.motion._cancel_parts
    assert list(parts) == [("D1", "twist")]
    assert [v for _i, v in parts[("D1", "twist")]] == [0.5, -0.4]
