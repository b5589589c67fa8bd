"""Seeded random obstacle layouts for the rover (used by planning and learning tests).

1-4 obstacles lie between the robot and the target, scattered around the line joining
them; every gap between obstacles is wide enough for the robot (diameter 0.3) to pass
with room to turn, and none starts near the robot or the target.
"""

from __future__ import annotations

import json
import math
import random
from pathlib import Path

from pug.session import bundled, make_session

MIN_GAP = 0.8  # between obstacle surfaces


def layout(seed: int) -> str:
    rng = random.Random(seed)
    rx, ry = 1.0 + rng.random(), 2.5 + 5.0 * rng.random()
    tx, ty = 8.0 + rng.random(), 2.5 + 5.0 * rng.random()
    heading = math.degrees(math.atan2(ty - ry, tx - rx)) + rng.uniform(-20.0, 20.0)
    wanted = rng.randint(1, 4)
    obstacles: list[tuple[float, float, float]] = []
    for _ in range(2000):
        if len(obstacles) == wanted:
            break
        f = rng.uniform(0.3, 0.75)
        ox = rx + f * (tx - rx)
        oy = ry + f * (ty - ry) + rng.uniform(-0.8, 0.8)
        r = rng.uniform(0.2, 0.4)
        if math.hypot(ox - rx, oy - ry) < r + 0.15 + 0.8 or math.hypot(ox - tx, oy - ty) < r + 0.4 + 0.6:
            continue
        if any(math.hypot(ox - x, oy - y) < r + rb + MIN_GAP for x, y, rb in obstacles):
            continue
        obstacles.append((ox, oy, r))
    entities = [f"(robot ^id R1 ^x {rx:.3f} ^y {ry:.3f} ^heading {heading:.2f} ^radius 0.15 ^fuel 50.0)"]
    entities += [
        f"(object ^id B{i + 1} ^type obstacle ^x {x:.3f} ^y {y:.3f} ^radius {r:.3f})"
        for i, (x, y, r) in enumerate(obstacles)
    ]
    entities.append(f"(object ^id T ^type target ^x {tx:.3f} ^y {ty:.3f} ^radius 0.4)")
    rover = bundled("kb/rover.pug")
    return (
        f'(include "{rover}")\n\n(scenario layout-{seed}\n  :world rover2d\n  :entities ('
        + "\n             ".join(entities)
        + ")\n  :goals ((robot-at ^id (R1 T)))\n  :max-cycles 1500)\n"
    )


def write_layout(seed: int, folder: Path) -> Path:
    path = Path(folder) / f"layout-{seed}.pug"
    path.write_text(layout(seed), encoding="utf-8")
    return path


def min_clearance(trace_path: Path) -> float:
    """Smallest gap between the robot's and any obstacle's surfaces over a trace."""
    import json

    gap = math.inf
    for line in Path(trace_path).read_text().splitlines():
        record = json.loads(line)
        if record["type"] != "cycle":
            continue
        ents = record["entities"]
        robot = ents["R1"]
        for e in ents.values():
            if e.get("type") == "obstacle":
                d = math.hypot(robot["x"] - e["x"], robot["y"] - e["y"])
                gap = min(gap, d - robot["radius"] - e["radius"])
    return gap


def run_traced(path, kbs=(), *, learn: bool, folder: Path):
    """Run a scenario as `pug run --trace folder/trace.jsonl` does: (session, result, trace path)."""
    trace = Path(folder) / "trace.jsonl"
    with open(trace, "w") as fh:
        session = make_session(path, kbs, learn=learn, trace_stream=fh)
        result = session.agent.run()
    return session, result, trace


def at_first_search():
    """The avoid-obstacles demo with the hand skills, stepped up to the motion planner's
    first search (the task plan is predicted to collide): (agent, planner, state, trees)."""
    session = make_session(bundled("scenarios/avoid-obstacles.pug"), [bundled("kb/rover-skills.pug")], learn=False)
    agent = session.agent
    planner = agent.motion
    while not planner.maintenance:
        agent.step()
    state = agent.inference.infer(agent.world.perceive())
    return agent, planner, state, agent.task.plan(agent.goals, state, agent.threshold)


def make_searches_fail(monkeypatch, planner) -> list:
    """Every search of `planner` finds nothing harmless that moves, and no kept plan
    stays valid; the back-off counters start from zero. Returns the list that gets
    one entry per search, to count them."""
    searched: list = []
    search = planner.search

    def failing(*args):
        searched.append(1)
        out = search(*args)
        planner._clean = False
        return out

    monkeypatch.setattr(planner, "search", failing)
    monkeypatch.setattr(planner, "_still_valid", lambda *args: [])
    planner._failed = planner._skip = 0
    return searched


def run_learning(text: str, folder: Path, name: str):
    """Write a rover scenario (text with {rover} for the bundled kb), run it learning
    from scratch with a trace: (result, trace path, trace records)."""
    path = folder / f"{name}.pug"
    path.write_text(text.format(rover=bundled("kb/rover.pug")), encoding="utf-8")
    _session, result, trace = run_traced(path, learn=True, folder=folder)
    return result, trace, [json.loads(line) for line in trace.read_text().splitlines()]
