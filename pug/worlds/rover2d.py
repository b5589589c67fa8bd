"""rover2d: the paper's §5.1 world (CONTRACT §4).

Ground truth is Cartesian: ^x ^y, and ^heading in degrees counter-clockwise from +x.
The agent perceives itself (radius, fuel, current controls) and every object
egocentrically: ^distance between centres and ^angle in degrees, positive to the
robot's right. Each step the robot first moves ^move-rate along its heading, then
turns right by ^turn-rate (heading decreases), which is exactly what the rover
knowledge base's processes predict. A move that would overlap an object is refused
and, for an obstacle, reported as a collision; the robot stays inside the 10 x 10
world. Moving burns one unit of fuel per unit of distance.
"""

from __future__ import annotations

import math

from pug.beliefs import Percepts
from pug.state import Controls
from pug.worlds.base import WorldEvent, entity_rows

SIZE = 10.0
MAX_MOVE = 0.1
MAX_TURN = 5.0
GEOMETRY = ("x", "y", "heading")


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
                attrs.setdefault("radius", 0.15)
                attrs.setdefault("fuel", 50.0)
                attrs["move-rate"] = 0.0
                attrs["turn-rate"] = 0.0
                self.robots.append(attrs)
            else:
                attrs.setdefault("radius", 0.4)
                attrs["_etype"] = etype
                self.objects.append(attrs)
        self.contacts: set[tuple] = set()

    def perceive(self) -> Percepts:
        robots, objects = [], {}
        for r in self.robots:
            robots.append({k: float(v) if k in ("fuel", "move-rate", "turn-rate", "radius") else v
                           for k, v in r.items() if k not in GEOMETRY})
        robot = self.robots[0] if self.robots else None
        for o in self.objects:
            row = {k: v for k, v in o.items() if k not in ("x", "y", "_etype")}
            if robot is not None:
                dx, dy = o["x"] - robot["x"], o["y"] - robot["y"]
                row["distance"] = math.hypot(dx, dy)
                bearing = math.degrees(math.atan2(dy, dx))
                row["angle"] = _wrap(robot["heading"] - bearing)
            objects.setdefault(o["_etype"], []).append(row)
        return {"robot": robots, **objects}

    def act(self, controls: Controls) -> None:
        for r in self.robots:
            m = controls.get((r["id"], "move-rate"), 0.0)
            t = controls.get((r["id"], "turn-rate"), 0.0)
            r["move-rate"] = max(-MAX_MOVE, min(MAX_MOVE, m))
            r["turn-rate"] = max(-MAX_TURN, min(MAX_TURN, t))

    def step(self) -> list[WorldEvent]:
        events = []
        for r in self.robots:
            m = r["move-rate"] if r["fuel"] > 0.0 else 0.0
            if abs(m) > r["fuel"]:
                m = math.copysign(r["fuel"], m)
            h = math.radians(r["heading"])
            x = r["x"] + m * math.cos(h)
            y = r["y"] + m * math.sin(h)
            x = min(max(x, r["radius"]), SIZE - r["radius"])
            y = min(max(y, r["radius"]), SIZE - r["radius"])
            blocked = False
            touching = set()
            for o in self.objects:
                gap = math.hypot(o["x"] - x, o["y"] - y) - (r["radius"] + o["radius"])
                if gap < 0.0:
                    blocked = True
                    if o.get("type") == "obstacle":
                        touching.add((r["id"], o["id"]))
            for pair in sorted(touching - self.contacts, key=str):
                events.append(WorldEvent("collision", pair))
            self.contacts = touching
            if not blocked:
                r["fuel"] = max(0.0, r["fuel"] - abs(math.hypot(x - r["x"], y - r["y"])))
                r["x"], r["y"] = x, y
            r["heading"] = _wrap(r["heading"] - r["turn-rate"])
        return events

    def truth(self) -> dict[object, dict]:
        out = {}
        for r in self.robots:
            out[r["id"]] = {k: r[k] for k in ("x", "y", "heading", "radius", "fuel")}
        for o in self.objects:
            out[o["id"]] = {"x": o["x"], "y": o["y"], "radius": o["radius"], "type": o.get("type")}
        return out

    def out_of_fuel(self) -> bool:
        return bool(self.robots) and all(r["fuel"] <= 0.0 for r in self.robots)


def _wrap(a: float) -> float:
    r = math.fmod(a + 180.0, 360.0)
    if r <= 0.0:
        r += 360.0
    return r - 180.0
