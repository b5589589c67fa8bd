"""The two worlds of CONTRACT §4: rover2d's geometry, limits, fuel, edges and collisions,
that the rover knowledge base's processes predict rover2d exactly, and the process world."""

from __future__ import annotations

import math

import pytest
from conftest import ROVER, kb_from
from hypothesis import given, settings
from hypothesis import strategies as st

from pug.beliefs import BeliefState
from pug.state import StateProcessor, apply_increments, with_controls
from pug.syntax import ast
from pug.worlds import WORLDS, GymWorld, ProcessWorld, Rover2D
from pug.worlds.rover2d import wrap180


def _value(v):
    if isinstance(v, (int, float)):
        return ast.Num(v)
    return ast.Sym(str(v))


def scenario(*entities, world="rover2d"):
    """A scenario from (type, {attr: value}) pairs."""
    patterns = tuple(ast.Pattern(t, tuple(ast.Slot(k, _value(v)) for k, v in attrs.items())) for t, attrs in entities)
    return ast.Scenario("test", world, patterns)


def robot(x=5.0, y=5.0, heading=0.0, fuel=50.0, **more):
    return ("robot", {"id": "R1", "x": x, "y": y, "heading": heading, "radius": 0.15, "fuel": fuel, **more})


def obj(ident, x, y, kind="target", radius=0.4):
    return ("object", {"id": ident, "type": kind, "x": x, "y": y, "radius": radius})


def seen(world, ident):
    return next(o for rows in world.perceive().values() for o in rows if o["id"] == ident)


def step(world, move=0.0, turn=0.0):
    world.act({("R1", "move-rate"): move, ("R1", "turn-rate"): turn})
    return world.step()


def test_worlds_are_registered():
    assert {name: w.make for name, w in WORLDS.items()} == {
        "rover2d": Rover2D,
        "process": ProcessWorld,
        "gym": GymWorld,
    }


# ---------------------------------------------------------------- rover2d perception


@pytest.mark.parametrize(
    ("heading", "x", "y", "angle"),
    [
        (0.0, 8.0, 5.0, 0.0),  # dead ahead
        (0.0, 5.0, 3.0, 90.0),  # facing +x, the object below is on the right
        (0.0, 5.0, 7.0, -90.0),  # ... above is on the left
        (90.0, 7.0, 5.0, 90.0),  # facing +y, +x is on the right
        (90.0, 3.0, 5.0, -90.0),
        (0.0, 2.0, 5.0, 180.0),  # behind: +180, never -180
        (45.0, 7.0, 7.0, 0.0),
    ],
)
def test_perceived_angle_is_positive_to_the_right(heading, x, y, angle):
    w = Rover2D(scenario(robot(heading=heading), obj("O1", x, y)))
    o = seen(w, "O1")
    assert o["angle"] == pytest.approx(angle, abs=1e-9)
    assert o["distance"] == pytest.approx(math.hypot(x - 5.0, y - 5.0))


def test_robot_perceives_itself_without_coordinates():
    w = Rover2D(scenario(robot(), obj("O1", 8.0, 5.0)))
    (me,) = w.perceive()["robot"]
    assert me == {"id": "R1", "radius": 0.15, "fuel": 50.0, "move-rate": 0.0, "turn-rate": 0.0}
    o = seen(w, "O1")
    assert set(o) == {"id", "type", "radius", "distance", "angle"}


def test_defaults_follow_the_paper():
    w = Rover2D(scenario(("robot", {"id": "R1", "x": 1.0, "y": 1.0}), ("object", {"id": "O1", "x": 2.0, "y": 2.0})))
    t = w.truth()
    assert t["R1"]["radius"] == 0.15 and t["R1"]["fuel"] == 50.0 and t["R1"]["heading"] == 0.0
    assert t["O1"]["radius"] == 0.4


def test_positive_turn_rate_turns_right():
    w = Rover2D(scenario(robot(heading=10.0), obj("O1", 8.0, 5.0)))
    a0 = seen(w, "O1")["angle"]
    step(w, turn=3.0)
    assert w.truth()["R1"]["heading"] == pytest.approx(7.0)
    assert seen(w, "O1")["angle"] == pytest.approx(a0 - 3.0)


def test_moving_follows_the_heading():
    w = Rover2D(scenario(robot(heading=90.0)))
    step(w, move=0.1)
    t = w.truth()["R1"]
    assert (t["x"], t["y"]) == (pytest.approx(5.0), pytest.approx(5.1))


# ---------------------------------------------------------------- rover2d limits and fuel


@pytest.mark.parametrize(("move", "turn", "moved", "turned"), [(1.0, 30.0, 0.1, 5.0), (-7.0, -9.0, -0.1, -5.0)])
def test_controls_are_clamped(move, turn, moved, turned):
    w = Rover2D(scenario(robot()))
    step(w, move, turn)
    t = w.truth()["R1"]
    assert t["x"] - 5.0 == pytest.approx(moved)
    assert t["heading"] == pytest.approx(-turned)
    me = w.perceive()["robot"][0]
    assert (me["move-rate"], me["turn-rate"]) == (moved, turned)


def test_uncommanded_controls_fall_to_zero():
    w = Rover2D(scenario(robot()))
    step(w, 0.1, 5.0)
    w.act({})
    w.step()
    me = w.perceive()["robot"][0]
    assert (me["move-rate"], me["turn-rate"]) == (0.0, 0.0)


def test_fuel_is_the_distance_travelled():
    w = Rover2D(scenario(robot()))
    for _ in range(10):
        step(w, move=-0.1)
    step(w, turn=5.0)  # turning is free
    assert w.truth()["R1"]["fuel"] == pytest.approx(49.0)


def test_out_of_fuel_stops_the_robot():
    w = Rover2D(scenario(robot(fuel=0.05)))
    step(w, move=0.1)
    t = w.truth()["R1"]
    assert t["x"] == pytest.approx(5.05) and t["fuel"] == 0.0
    assert w.out_of_fuel()
    step(w, move=0.1)
    assert w.truth()["R1"]["x"] == pytest.approx(5.05)


@pytest.mark.parametrize(("heading", "attr", "limit"), [(0.0, "x", 9.85), (180.0, "x", 0.15), (90.0, "y", 9.85)])
def test_world_edges_hold_the_robot(heading, attr, limit):
    w = Rover2D(
        scenario(
            robot(
                x=9.8 if heading == 0.0 else (0.2 if heading == 180.0 else 5.0),
                y=9.8 if heading == 90.0 else 5.0,
                heading=heading,
            )
        )
    )
    for _ in range(5):
        step(w, move=0.1)
    assert w.truth()["R1"][attr] == pytest.approx(limit)
    assert w.truth()["R1"]["fuel"] == pytest.approx(50.0 - 0.05)  # only the distance actually moved


# ---------------------------------------------------------------- rover2d collisions


def test_move_into_an_obstacle_is_refused_and_reported_once():
    # centre distance 0.6 = radii 0.45 + gap 0.15: a 0.1 step is fine, the next is refused
    w = Rover2D(scenario(robot(), obj("O1", 5.6, 5.0, "obstacle", 0.3)))
    assert step(w, 0.1) == []
    x = w.truth()["R1"]["x"]
    events = step(w, 0.1)
    assert [(e.kind, e.entities) for e in events] == [("collision", ("R1", "O1"))]
    assert w.truth()["R1"]["x"] == x
    assert w.truth()["R1"]["fuel"] == pytest.approx(49.9)
    assert step(w, 0.1) == []  # still pressing: the same contact
    step(w, 0.0)  # backs off the contact
    assert len(step(w, 0.1)) == 1  # a new one


def test_touching_a_target_is_refused_but_no_collision():
    w = Rover2D(scenario(robot(), obj("O1", 5.6, 5.0, "target", 0.4)))
    assert step(w, 0.1) == []
    assert w.truth()["R1"]["x"] == 5.0


def test_a_robot_inside_an_object_may_move_out():
    w = Rover2D(scenario(robot(heading=180.0), obj("O1", 5.3, 5.0, "obstacle", 0.3)))
    assert step(w, 0.1) == []
    assert w.truth()["R1"]["x"] == pytest.approx(4.9)


def test_history_records_each_step_and_reset_restarts():
    w = Rover2D(scenario(robot(), obj("O1", 8.0, 5.0)))
    for _ in range(3):
        step(w, 0.1, 1.0)
    assert len(w.history) == 4 and w.history[0]["R1"]["x"] == 5.0 and w.history[-1] == w.truth()
    w.reset()
    assert len(w.history) == 1 and w.truth()["R1"]["x"] == 5.0 and w.truth()["R1"]["heading"] == 0.0


# ---------------------------------------------------------------- the kb predicts rover2d


@pytest.fixture(scope="module")
def rover_dynamics():
    kb = kb_from(ROVER)
    return kb, StateProcessor(kb)


@settings(max_examples=150, deadline=None)
@given(
    rx=st.floats(2.0, 8.0),
    ry=st.floats(2.0, 8.0),
    heading=st.floats(-180.0, 180.0),
    d=st.floats(0.7, 4.0),
    bearing=st.floats(-180.0, 180.0),
    move=st.floats(-0.1, 0.1),
    turn=st.floats(-5.0, 5.0),
)
def test_processes_predict_one_rover2d_step(rover_dynamics, rx, ry, heading, d, bearing, move, turn):
    kb, processor = rover_dynamics
    ox, oy = rx + d * math.cos(math.radians(bearing)), ry + d * math.sin(math.radians(bearing))
    w = Rover2D(scenario(robot(rx, ry, heading), obj("O1", ox, oy, "obstacle", 0.3)))
    controls = {("R1", "move-rate"): move, ("R1", "turn-rate"): turn}
    now = with_controls(w.perceive(), controls, kb.control_attrs())
    predicted = apply_increments(now, processor.predict(BeliefState(now)))
    w.act(controls)
    w.step()
    actual = w.perceive()
    p, a = predicted["object"][0], actual["object"][0]
    assert p["distance"] == pytest.approx(a["distance"], abs=1e-9)
    assert wrap180(p["angle"] - a["angle"]) == pytest.approx(0.0, abs=1e-7)
    assert predicted["robot"][0]["fuel"] == pytest.approx(actual["robot"][0]["fuel"], abs=1e-12)


# ---------------------------------------------------------------- the process world

CART = """
(control cart ^force :max 1.0)
(process (push ?c)
  :elements ((cart ^id ?c ^force ?f))
  :changes ((cart ^id ?c ^position (* 0.5 ?f))))
(process (drift ?c)
  :elements ((cart ^id ?c ^position ?x))
  :changes ((cart ^id ?c ^position 0.25 ^fuel -1.0)))
"""


@pytest.fixture
def cart_world(kb_text):
    kb = kb_text(CART)
    sc = scenario(
        ("cart", {"id": "C1", "position": 0.0, "fuel": 2.0}), ("post", {"id": "P1", "position": 9.0}), world="process"
    )
    return ProcessWorld(sc, kb)


def test_process_world_perceives_entities_as_listed(cart_world):
    p = cart_world.perceive()
    assert p == {
        "cart": [{"id": "C1", "position": 0.0, "fuel": 2.0, "force": 0.0}],
        "post": [{"id": "P1", "position": 9.0}],
    }
    p["cart"][0]["position"] = 99.0  # a copy: the world is unchanged
    assert cart_world.truth()["C1"]["position"] == 0.0


def test_process_world_sums_increments_and_clamps_controls(cart_world):
    cart_world.act({("C1", "force"): 5.0})  # clamped to 1.0
    cart_world.step()
    t = cart_world.truth()["C1"]
    assert t["force"] == 1.0
    assert t["position"] == pytest.approx(0.5 + 0.25)
    assert t["fuel"] == 1.0
    cart_world.act({})  # uncommanded: zero
    cart_world.step()
    t = cart_world.truth()["C1"]
    assert t["force"] == 0.0 and t["position"] == pytest.approx(1.0)
    assert cart_world.out_of_fuel()
    assert cart_world.truth()["P1"] == {"position": 9.0}
    assert len(cart_world.history) == 3


def test_process_world_reset(cart_world):
    cart_world.act({("C1", "force"): -1.0})
    cart_world.step()
    cart_world.reset()
    assert cart_world.truth()["C1"] == {"position": 0.0, "fuel": 2.0, "force": 0.0}
