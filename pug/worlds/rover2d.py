"""rover2d: the paper's §5.1 world (CONTRACT §4).

Ground truth is Cartesian: ^x ^y, and ^heading in degrees counter-clockwise from +x, in
a 10 x 10 square. The agent perceives each robot (its ^id, ^radius, ^fuel and current
controls; never its own coordinates) and every object egocentrically from the first
robot: ^distance between centres and ^angle in degrees, in (-180, 180], positive when
the object is to the robot's right.

Each step, per robot:

1. the commanded ^move-rate (clamped to +-0.1, and to the fuel left) moves the robot
   along its heading, cut short where the robot meets the world's edge (it stops
   there on the line of its heading; it does not slide along the edge, where the
   knowledge base predicts nothing);
2. a move that would make the robot overlap an object more than it already does is
   refused (the robot stays put). Touching an *obstacle* this way is a collision,
   reported once per contact: it is reported again only after a step without contact.
   Moving away from an overlap is always allowed, so a robot can never be trapped;
3. fuel falls by the distance actually travelled (one unit per unit);
4. the commanded ^turn-rate (clamped to +-5 degrees) turns the robot right: heading
   decreases by it, so every object's ^angle changes by -t.

Step 1 then 4 is exactly what the rover knowledge base's processes predict
(move-wrt-object with *dd and *da, then turn-wrt-object; move-wrt-edge and
turn-wrt-edge for the edges), away from edges and objects; at an edge or an object the
move is cut short or refused, so the robot never leaves the line they predict, and the
kb's robot-beyond-edge and robot-penetrating say where that happens (mental simulation
sees every contact the world can make).

`history` holds the ground truth (`truth()`) before the first step and after each one,
so `history[k]` is the state the agent saw on cycle k; plots are drawn from it.
"""

from __future__ import annotations

import math

from pug.beliefs import Percepts
from pug.state import Controls
from pug.worlds.base import WorldEvent, entity_rows
from pug.worlds.entities import Attribute, EntityType, WorldInfo

SIZE = 10.0
MAX_MOVE = 0.1
MAX_TURN = 5.0
ROBOT_RADIUS = 0.15
OBJECT_RADIUS = 0.4
FUEL = 50.0
FUEL_EPSILON = 1e-9
EDGES = {"east": 0.0, "north": 90.0, "west": 180.0, "south": -90.0}  # edge -> bearing of its outward normal
EDGE_RANGE = 1.5  # an edge is perceived while the robot's centre is this near its line
GEOMETRY = ("x", "y", "heading")  # ground truth the robot does not perceive of itself
_ROBOT_FLOATS = ("fuel", "move-rate", "turn-rate", "radius")


class Rover2D:
    def __init__(self, scenario, kb=None) -> None:
        self.scenario = scenario
        self.reset()

    def reset(self) -> None:
        self.robots: list[dict] = []
        self.objects: list[dict] = []
        for etype, attrs in entity_rows(self.scenario.entities):
            attrs = dict(attrs)
            if etype == "robot":
                attrs.setdefault("heading", 0.0)
                attrs.setdefault("radius", ROBOT_RADIUS)
                attrs.setdefault("fuel", FUEL)
                attrs["move-rate"] = 0.0
                attrs["turn-rate"] = 0.0
                self.robots.append(attrs)
            else:
                attrs.setdefault("radius", OBJECT_RADIUS)
                attrs["_etype"] = etype
                self.objects.append(attrs)
        self.contacts: set[tuple] = set()
        self.history: list[dict] = [self.truth()]

    # ------------------------------------------------------------ perception
    def perceive(self) -> Percepts:
        robots, objects = [], {}
        for r in self.robots:
            robots.append({k: float(v) if k in _ROBOT_FLOATS else v for k, v in r.items() if k not in GEOMETRY})
        robot = self.robots[0] if self.robots else None
        for o in self.objects:
            row = {k: v for k, v in o.items() if k not in ("x", "y", "_etype")}
            if robot is not None:
                row["distance"], row["angle"] = egocentric(robot, o)
            objects.setdefault(o["_etype"], []).append(row)
        if robot is not None:
            edges = ((ident, edge_percept(robot, ident)) for ident in EDGES)
            objects["edge"] = [{"id": ident, **e} for ident, e in edges if e["distance"] <= EDGE_RANGE]
        return {"robot": robots, **objects}

    # ------------------------------------------------------------ action
    def act(self, controls: Controls) -> None:
        """Set each robot's controls for the next step; uncommanded ones are zero."""
        for r in self.robots:
            m = controls.get((r["id"], "move-rate"), 0.0)
            t = controls.get((r["id"], "turn-rate"), 0.0)
            r["move-rate"] = _clamp(float(m), MAX_MOVE)
            r["turn-rate"] = _clamp(float(t), MAX_TURN)

    def step(self) -> list[WorldEvent]:
        events = []
        touching: set[tuple] = set()
        for r in self.robots:
            m = r["move-rate"] if r["fuel"] > 0.0 else 0.0
            if abs(m) > r["fuel"]:
                m = math.copysign(r["fuel"], m)
            x, y = _along_heading(r, m)
            blocked = False
            for o in self.objects:
                reach = r["radius"] + o["radius"]
                gap = math.hypot(o["x"] - x, o["y"] - y) - reach
                if gap < 0.0 and gap < math.hypot(o["x"] - r["x"], o["y"] - r["y"]) - reach:
                    blocked = True
                    if o.get("type") == "obstacle":
                        touching.add((r["id"], o["id"]))
            if not blocked:
                left = r["fuel"] - math.hypot(x - r["x"], y - r["y"])
                r["fuel"] = left if left > FUEL_EPSILON else 0.0  # no crawling on rounding dust
                r["x"], r["y"] = x, y
            r["heading"] = wrap180(r["heading"] - r["turn-rate"])
        for pair in sorted(touching - self.contacts, key=str):
            events.append(WorldEvent("collision", pair))
        self.contacts = touching
        self.history.append(self.truth())
        return events

    # ------------------------------------------------------------ observation
    def truth(self) -> dict[object, dict]:
        out = {}
        for r in self.robots:
            out[r["id"]] = {k: r[k] for k in ("x", "y", "heading", "radius", "fuel")}
        for o in self.objects:
            out[o["id"]] = {"x": o["x"], "y": o["y"], "radius": o["radius"], "type": o.get("type")}
        return out

    def out_of_fuel(self) -> bool:
        return bool(self.robots) and all(r["fuel"] <= 0.0 for r in self.robots)


def egocentric(robot: dict, obj: dict) -> tuple[float, float]:
    """(distance between centres, angle in degrees, positive to the robot's right)."""
    dx, dy = obj["x"] - robot["x"], obj["y"] - robot["y"]
    bearing = math.degrees(math.atan2(dy, dx))
    return math.hypot(dx, dy), wrap180(robot["heading"] - bearing)


def edge_percept(robot: dict, edge: str) -> dict[str, float]:
    """An edge of the world seen from the robot: ^distance from the robot's centre to
    the edge's line, and ^angle of the way out through it (its outward normal), in
    degrees, positive to the robot's right, as for objects. Moving m forward changes
    the distance by -m cos(angle); a turn changes the angle by -t and moving leaves it."""
    bearing = EDGES[edge]
    pos = robot["x"] if bearing in (0.0, 180.0) else robot["y"]
    distance = SIZE - pos if bearing in (0.0, 90.0) else pos
    return {"distance": distance, "angle": wrap180(robot["heading"] - bearing)}


def wrap180(a: float) -> float:
    """An angle in degrees brought into (-180, 180]."""
    r = math.fmod(a + 180.0, 360.0)
    if r <= 0.0:
        r += 360.0
    return r - 180.0


def _along_heading(robot: dict, m: float) -> tuple[float, float]:
    """Where a move of m along the robot's heading ends: cut short where the robot
    meets the world's edge, never slid along it. A move cut short lies on the line the
    knowledge predicts (which says, through the perceived edges, where it is cut),
    while a slide goes where nothing predicts (clutter seeds 303, 437 and 582 slid into
    an obstacle beside the edge on e0fa9bd)."""
    h = math.radians(robot["heading"])
    lo, hi = robot["radius"], SIZE - robot["radius"]
    f = 1.0  # the share of the move that stays inside
    for pos, d in ((robot["x"], m * math.cos(h)), (robot["y"], m * math.sin(h))):
        if pos + d > hi and d > 0.0:
            f = min(f, (hi - pos) / d)
        elif pos + d < lo and d < 0.0:
            f = min(f, (lo - pos) / d)
    f = max(f, 0.0)
    return robot["x"] + f * m * math.cos(h), robot["y"] + f * m * math.sin(h)


def _clamp(v: float, m: float) -> float:
    return max(-m, min(m, v))


# ---------------------------------------------------------------- what a scenario may say

_INSIDE = " (the robot must start inside the 10 x 10 square)"
ENTITY_TYPES = (
    EntityType(
        "robot",
        (
            Attribute("id", "any", required=True),
            Attribute("x", required=True, low=0.0, high=SIZE, why=_INSIDE),
            Attribute("y", required=True, low=0.0, high=SIZE, why=_INSIDE),
            Attribute("heading"),
            Attribute("radius", positive=True),
            Attribute("fuel", low=0.0, why=" (fuel cannot be negative)"),
        ),
        derived=("move-rate", "turn-rate"),
        hidden=GEOMETRY,
    ),
    EntityType(
        "object",
        (
            Attribute("id", "any", required=True),
            Attribute("type", "symbol", required=True, choices=("target", "obstacle")),
            Attribute("x", required=True),
            Attribute("y", required=True),
            Attribute("radius", positive=True),
        ),
        derived=("distance", "angle"),
        hidden=("x", "y"),
    ),
)

WORLD = WorldInfo(
    "rover2d",
    Rover2D,
    "the paper's §5.1 world: robots and circular objects in a 10 x 10 square",
    ENTITY_TYPES,
    percepts=lambda scenario, kb: Rover2D(scenario).perceive(),
)
