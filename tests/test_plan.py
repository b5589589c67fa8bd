"""Planning (issue 4): mental simulation, motion planning, task planning."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from layouts import min_clearance, run_traced, write_layout

from pug.motion import MotionPlanner
from pug.session import bundled, make_session
from pug.simulate import Simulator
from pug.state import Goal, StateProcessor
from pug.syntax.loader import load, parse_text
from pug.task import TaskPlanner
from pug.worlds import ProcessWorld, Rover2D

HAND = bundled("kb/rover-skills.pug")
SCENARIOS = bundled("scenarios")


def _run(path, kbs=(), learn=False, tmp_path=None):
    return run_traced(path, kbs, learn=learn, folder=tmp_path)


def _cycles(trace):
    return [r for r in map(json.loads, Path(trace).read_text().splitlines()) if r["type"] == "cycle"]


# ---------------------------------------------------------------- simulation


def test_simulation_matches_the_process_world_step_for_step():
    """With the agent's processes as the true dynamics, simulating an intention set
    predicts exactly what the process world does."""
    kb = load([bundled("scenarios/door.pug"), bundled("kb/door.pug")])
    kb2 = load([bundled("scenarios/door.pug")])
    scenario = next(iter(kb.scenarios.values()))
    # hand-written skills for the door, so nothing is learned
    for form in parse_text(DOOR_SKILLS).forms:
        kb.add(form)
    processor = StateProcessor(kb)
    world = ProcessWorld(scenario, kb2)
    state = processor.inference.infer(world.perceive())
    planner = TaskPlanner(processor)
    [tree] = planner.plan([Goal("door-open", "D1")], state, 0.99)
    assert [i.skill for i in tree.executing()] == ["twist-open"]  # push is not afforded yet
    intentions = [i for name in ("push-open", "twist-open") for i in processor.skills[name].instances(state)]
    sim = Simulator(processor)
    for _ in range(15):
        active = [i for i in intentions if processor.skills[i.skill].affordance(i, state) > 0]
        predicted = sim.step(state, intentions)
        world.act(processor.controls(active, state))
        world.step()
        actual = world.perceive()
        assert predicted.percepts["door"] == actual["door"]
        state = processor.inference.infer(actual)


DOOR_SKILLS = """
(concept (can-push ^id ?d) :elements ((door ^id ?d ^latch ?l))
  :veracity (cond ((>= ?l 1.0) 0.0) (t (- 1.0 ?l))))
(concept (latched ^id ?d) :elements ((door ^id ?d ^latch ?l)) :veracity ?l)
(skill (push-open ?d) :elements ((door ^id ?d) (agent ^id ?a))
  :conditions ((can-push ^id ?d)) :control ((agent ^id ?a ^push +)) :target (door-open ^id ?d))
(skill (twist-open ?d) :elements ((door ^id ?d) (agent ^id ?a))
  :conditions ((latched ^id ?d)) :control ((agent ^id ?a ^twist +)) :target (can-push ^id ?d))
"""


# ---------------------------------------------------------------- task planning


def test_task_planning_builds_the_and_tree_of_the_paper_s_120_degree_example(tmp_path):
    """§3.3: 3.0 from O1 at 120 degrees, move-to's affordance is 0, so it waits while its
    condition affords-move-to becomes a subgoal served by turn-right-to, which runs."""
    scenario = tmp_path / "s120.pug"
    x = 5.0 + 3.0 * math.cos(math.radians(-120.0))
    y = 5.0 + 3.0 * math.sin(math.radians(-120.0))
    scenario.write_text(
        f'(include "{bundled("kb/rover.pug")}")\n'
        f"(scenario s120 :entities ((robot ^id R1 ^x 5.0 ^y 5.0 ^heading 0.0 ^radius 0.15 ^fuel 50.0)\n"
        f"  (object ^id O1 ^type target ^x {x} ^y {y} ^radius 0.4)) :goals ((robot-at ^id (R1 O1))))\n"
    )
    session = make_session(scenario, [HAND], learn=False)
    agent = session.agent
    state = agent.inference.infer(agent.world.perceive())
    o1 = next(o for o in state.percepts["object"] if o["id"] == "O1")
    assert o1["angle"] == pytest.approx(120.0)
    [tree] = agent.task.plan(agent.goals, state, agent.threshold)
    assert tree.lines() == [
        "(robot-at ^id (R1 O1)) v=0.755",
        "  AND (move-to R1 O1) affordance=0.000 [wait]",
        "    (affords-move-to ^id (R1 O1)) v=0.000",
        "      AND (turn-right-to R1 O1) affordance=1.000 [run]",
    ]
    assert [i.text() for i in tree.executing()] == ["(turn-right-to R1 O1)"]


def test_task_plan_adds_the_supporting_skill_while_the_affordance_is_partial(tmp_path):
    session = make_session(SCENARIOS / "turn-and-approach.pug", [HAND], learn=False)
    agent = session.agent
    world = agent.world
    world.robots[0]["heading"] = 40.0  # O1 now 40 degrees to the right: move-to partly afforded
    state = agent.inference.infer(world.perceive())
    [tree] = agent.task.plan(agent.goals, state, agent.threshold)
    assert {i.skill for i in tree.executing()} == {"move-to", "turn-right-to"}


# ---------------------------------------------------------------- motion planning


def test_motion_planner_prefers_the_higher_utility_intention_set():
    """Facing an obstacle, the task plan alone is predicted to collide; the planner picks
    a set with avoidance whose simulated value is higher and predicts no collision."""
    session = make_session(SCENARIOS / "avoid-obstacles.pug", [HAND], learn=False)
    agent = session.agent
    world: Rover2D = agent.world
    world.robots[0]["x"] = 3.0  # O1 1.5 ahead
    state = agent.inference.infer(world.perceive())
    trees = agent.task.plan(agent.goals, state, agent.threshold)
    base = [i for t in trees for i in t.executing()]
    motion: MotionPlanner = agent.motion
    goals = [t.goal for t in trees]
    base_t = motion.simulator.rollout(state, base, goals, agent.threshold)
    assert base_t.negatives, "the bare task plan should be predicted to collide"
    chosen = motion.plan(trees, state)
    chosen_t = motion.simulator.rollout(state, chosen, goals, agent.threshold)
    assert motion.value(chosen_t, goals) > motion.value(base_t, goals)
    assert not chosen_t.negatives
    assert any(i.target.negated and i.target.predicate == "in-collision-cone" for i in chosen)
    assert [n.goal.text() for n in motion.maintenance][0] == "(not (in-collision-cone ^id (R1 O1)))"


def test_retrieval_failures_are_events_with_where(tmp_path):
    _s, result, trace = _run(SCENARIOS / "avoid-obstacles.pug", learn=False, tmp_path=tmp_path)
    records = [json.loads(line) for line in trace.read_text().splitlines()]
    failures = [r for r in records if r["type"] == "retrieval-failure"]
    assert failures and failures[0] == {
        "type": "retrieval-failure",
        "cycle": 0,
        "goal": "(robot-at ^id (R1 O4))",
        "where": "task-planning",
    }
    assert not result.achieved


def _assert_safe_and_reached(session, result, trace):
    assert result.achieved, result.reason
    assert result.collisions == 0
    for record in _cycles(trace):
        robot = record["entities"]["R1"]
        for e in record["entities"].values():
            if e.get("type") == "obstacle":
                assert math.hypot(robot["x"] - e["x"], robot["y"] - e["y"]) > robot["radius"] + e["radius"]


def test_avoid_obstacles_with_hand_skills_reaches_o4_and_bends_around_o1(tmp_path):
    session, result, trace = _run(SCENARIOS / "avoid-obstacles.pug", [HAND], tmp_path=tmp_path)
    _assert_safe_and_reached(session, result, trace)
    ys = [r["entities"]["R1"]["y"] for r in _cycles(trace)]
    xs = [r["entities"]["R1"]["x"] for r in _cycles(trace)]
    # alongside O1 (centre x 4.5, radius 0.3) the robot is off the straight line by more
    # than both radii: the path bends around it
    beside_o1 = [abs(y - 5.0) for x, y in zip(xs, ys, strict=True) if 4.2 <= x <= 4.8]
    assert beside_o1 and min(beside_o1) > 0.15 + 0.3
    assert min_clearance(trace) > 0.0


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(20))
def test_random_layouts_with_hand_skills(seed, tmp_path):
    path = write_layout(seed, tmp_path)
    session, result, trace = _run(path, [HAND], tmp_path=tmp_path)
    _assert_safe_and_reached(session, result, trace)
