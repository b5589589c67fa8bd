"""`pug view TRACE -o FILE.html`: one self-contained HTML page to scrub through a run.

The page is the template pug/viewer.html (package data) with the run's data put in as
JSON: no network access, no external scripts or styles. It shows, at the cycle under
the scrubber, the world (rover2d drawn to scale with the path so far, collisions, and
at trace level `simulation` the candidates' simulated paths; a process world as time
series of every entity's attributes with a cursor), the goals beside the threshold,
the intentions that run or wait with their affordances, the controls and who set
them, the plan tree and motion-plan candidates (trace level `plans`), the beliefs
with veracities and utilities, and the events so far (learning, intentions,
collisions, cancelling controls).
"""

from __future__ import annotations

import json
import math
from importlib.resources import files
from pathlib import Path

from pug.errors import PugError
from pug.explain import story
from pug.fmt import write_atomic
from pug.trace import read_records
from pug.worlds.rover2d import SIZE

SLOT = "/*PUG_DATA*/"


def write_view(trace_path, out_path) -> Path:
    """Write the page for the trace at `trace_path` to `out_path` (atomically)."""
    out_path = Path(out_path)
    parent = out_path.parent if str(out_path.parent) else Path(".")
    if not parent.is_dir():
        raise PugError(None, f"cannot write {out_path}: no such directory {parent}")
    if out_path.is_dir():
        raise PugError(None, f"cannot write {out_path}: it is a directory")
    page = render(view_data(read_records(trace_path), str(trace_path)))
    try:
        write_atomic(out_path, page)
    except OSError as exc:
        raise PugError(None, f"cannot write {out_path}: {exc.strerror or exc}") from None
    return out_path


def render(data: dict) -> str:
    template = files("pug").joinpath("viewer.html").read_text(encoding="utf-8")
    # "</" would end the <script> element early; JSON allows "<\/" for it
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    return template.replace(SLOT, payload, 1)


def view_data(records: list[dict], name: str = "trace") -> dict:
    """The page's data: plain JSON, aligned on the trace's cycle records."""
    header = next((r for r in records if r["type"] == "header"), {})
    cycles = [_cycle(r) for r in records if r["type"] == "cycle"]
    if not cycles:
        raise PugError(None, f"trace {name} holds no cycle records")
    summary = next((r for r in reversed(records) if r["type"] == "summary"), None)
    world = header.get("world") or (
        "rover2d" if any("heading" in a for a in cycles[0]["entities"].values()) else "process"
    )
    robots = [i for i, a in cycles[0]["entities"].items() if "heading" in a and "x" in a]
    plans = {r["cycle"]: _without_type(r) for r in records if r["type"] == "plan"}
    data = {
        "scenario": header.get("scenario", "?"),
        "world": world,
        "level": header.get("trace_level", "cycles"),
        "threshold": header.get("options", {}).get("threshold"),
        "achieved": bool(summary and summary["achieved"]),
        "outcome": _outcome(summary),
        "size": SIZE,
        "robots": robots,
        "cycles": cycles,
        "plans": plans,
        "simulated": _simulated(records, cycles, plans, robots) if world == "rover2d" else {},
        "series": _series(cycles) if world != "rover2d" else [],
        "goalSeries": _aligned(cycles, lambda c: {g["goal"]: g["veracity"] for g in c.get("goals", [])}),
        "affordanceSeries": _aligned(cycles, lambda c: c.get("affordances", {})),
        "events": _events(records),
    }
    return data


def _cycle(r: dict) -> dict:
    keep = ("cycle", "entities", "controls", "intentions", "beliefs", "goals", "affordances")
    out = {k: r[k] for k in keep if k in r}
    out["beliefs"] = [{k: _finite(v) for k, v in b.items()} for b in out.get("beliefs", [])]
    return out


def _without_type(r: dict) -> dict:
    return {k: v for k, v in r.items() if k != "type"}


def _finite(v):
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _outcome(summary: dict | None) -> str:
    if summary is None:
        return "the trace has no summary (the run did not finish)"
    if summary["achieved"]:
        return f"achieved in {summary['cycles']} cycles, {summary['collisions']} collisions"
    return f"not achieved: {summary.get('reason', '?')} (cycle {summary['cycles']}), {summary['collisions']} collisions"


def _aligned(cycles: list[dict], values_of) -> dict[str, list]:
    """name -> one value per cycle (None where the name is absent)."""
    out: dict[str, list] = {}
    for k, c in enumerate(cycles):
        for name, v in values_of(c).items():
            out.setdefault(name, [None] * len(cycles))[k] = v
    return out


def _series(cycles: list[dict]) -> list[dict]:
    """Every numeric attribute of every entity over the cycles (a process world)."""
    out = _aligned(
        cycles,
        lambda c: {
            f"{ident} ^{attr}": v
            for ident, attrs in c["entities"].items()
            for attr, v in attrs.items()
            if isinstance(v, (int, float)) and not isinstance(v, bool)
        },
    )
    return [{"name": name, "values": values} for name, values in out.items()]


def _simulated(records, cycles, plans, robots) -> dict[int, list[dict]]:
    """Each cycle's simulated candidates as robot paths in world coordinates (trace
    level simulation). Simulated states hold what the agent perceives — its controls,
    not its position — so the path is dead-reckoned from the true pose at that cycle
    with rover2d's kinematics: move along the heading, then turn right by turn-rate."""
    if not robots:
        return {}
    robot = robots[0]
    at = {c["cycle"]: c["entities"].get(robot) for c in cycles}
    out: dict[int, list[dict]] = {}
    for r in records:
        if r["type"] != "simulation" or at.get(r["cycle"]) is None:
            continue
        chosen = [c.get("chosen", False) for c in plans.get(r["cycle"], {}).get("candidates", [])]
        paths = []
        for k, cand in enumerate(r["candidates"]):
            pose = at[r["cycle"]]
            x, y, heading = pose["x"], pose["y"], pose.get("heading", 0.0)
            path = [[x, y]]
            for state in cand["states"]:
                me = state["entities"].get(robot, {})
                move, turn = me.get("move-rate", 0.0), me.get("turn-rate", 0.0)
                x += move * math.cos(math.radians(heading))
                y += move * math.sin(math.radians(heading))
                heading -= turn
                path.append([round(x, 4), round(y, 4)])
            paths.append({"intentions": cand["intentions"], "chosen": k < len(chosen) and chosen[k], "path": path})
        out[r["cycle"]] = paths
    return out


def _events(records: list[dict]) -> list[dict]:
    """The story (as the console tells it) with each event's cycle."""
    out = []
    for r in records:
        told = story(r)
        if told is None:
            continue
        (label, _style), rest = told
        event = {"cycle": r.get("cycle", 0), "type": r["type"], "text": label + rest}
        if r["type"] == "collision":
            event["entities"] = [str(e) for e in r["entities"]]
        out.append(event)
    return out
