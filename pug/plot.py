"""Drawing a run (`pug run --plot FILE.png|.svg`), in the style of the paper's Figure 1.

For worlds with positions (rover2d): the 10 x 10 world, each target as a large filled
circle and each obstacle as a smaller filled circle (both drawn at their true radii),
the robot's trajectory as clear circles of the robot's radius, one every time it has
moved about a radius, and labels with the object ids. For worlds without positions
(process): each numeric attribute of each entity over the cycles, one panel an entity.

The trajectory comes, in order of preference, from the agent's `history`, the world's
`history` (a list of per-cycle `truth()` dicts; both worlds keep one), or the trace file
written during the run. Matplotlib's object API is used with the Agg canvas, so no
display is needed and no global backend is changed.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from pug.errors import PugError

FORMATS = ("png", "svg", "pdf")
# the records a plot is drawn from (pug.events kinds)
PLOTTED = ("header", "cycle", "intention-started", "intention-stopped", "collision", "stop", "summary")
WORLD_SIZE = 10.0
TARGET_COLOUR = "#2b6a3a"
OBSTACLE_COLOUR = "#8c2d2d"
OTHER_COLOUR = "#777777"
ROBOT_COLOUR = "#1f4e9c"


def check_plot_path(path) -> str:
    """The format for `path`, or a user error, so a bad --plot fails before the run."""
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise PugError(None, f"cannot plot to {path}: the name must end in .png or .svg")
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir() or not parent.is_dir():
        raise PugError(
            None,
            f"cannot write plot {path}: no such directory"
            if not parent.is_dir()
            else f"cannot write plot {path}: it is a directory",
        )
    return fmt


def plot_run(session, path, trace_path=None, records=None) -> None:
    """Draw the run of `session` to `path` (.png, .svg or .pdf)."""
    fmt = check_plot_path(path)
    path = Path(path)
    history = run_history(session, trace_path)
    title = _title(session, len(history) - 1)
    fig = plot_history(history, title=title, world=getattr(session.scenario, "world", None))
    try:
        fig.savefig(path, format=fmt, dpi=120)
    except OSError as exc:
        raise PugError(None, f"cannot write plot {path}: {exc.strerror or exc}") from None


def run_history(session, trace_path=None) -> list[dict]:
    """Per-cycle ground truth (id -> attributes), from wherever the run left it."""
    agent = getattr(session, "agent", None)
    for owner in (agent, getattr(agent, "world", None)):
        history = getattr(owner, "history", None)
        if history:
            return [_str_keys(h) for h in history]
    if trace_path is not None:
        history = read_trace(trace_path)
        if history:
            return history
    world = getattr(agent, "world", None)
    return [_str_keys(world.truth())] if world is not None else []


def read_trace(trace_path) -> list[dict]:
    """The `entities` of every `cycle` record of a trace file, in order."""
    out = []
    try:
        with open(trace_path, encoding="utf-8") as stream:
            for line in stream:
                line = line.strip()
                if not line:
                    continue
                record = json.loads(line)
                if record.get("type") == "cycle":
                    out.append(record.get("entities", {}))
    except OSError as exc:
        raise PugError(None, f"cannot read trace {trace_path}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise PugError(None, f"trace {trace_path} is not JSON lines: {exc}") from None
    return out


def plot_history(history: list[dict], *, title: str = "", world: str | None = None):
    """A matplotlib Figure of the run (spatial if entities have x and y)."""
    spatial = world == "rover2d" or (
        world is None and history and any("x" in a and "y" in a for a in history[0].values())
    )
    return _spatial(history, title) if spatial else _series(history, title)


# ---------------------------------------------------------------- rover2d


def _spatial(history: list[dict], title: str):
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    fig = Figure(figsize=(6.0, 6.0))
    ax = fig.add_subplot()
    ax.set_xlim(0.0, WORLD_SIZE)
    ax.set_ylim(0.0, WORLD_SIZE)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.grid(True, color="#e6e6e6", linewidth=0.6)
    ax.set_axisbelow(True)
    if title:
        ax.set_title(title, fontsize=10)
    if not history:
        return fig
    first, last = history[0], history[-1]
    robots = [i for i, a in first.items() if "heading" in a and "x" in a]
    for ident, attrs in last.items():
        if ident in robots or "x" not in attrs:
            continue
        kind = attrs.get("type")
        colour = {"target": TARGET_COLOUR, "obstacle": OBSTACLE_COLOUR}.get(kind, OTHER_COLOUR)
        r = float(attrs.get("radius", 0.4))
        ax.add_patch(Circle((attrs["x"], attrs["y"]), r, facecolor=colour, edgecolor="black", linewidth=0.8, zorder=2))
        ax.annotate(
            str(ident),
            (attrs["x"], attrs["y"] + r),
            xytext=(0, 3),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=9,
            zorder=4,
        )
    for ident in robots:
        points = [(h[ident]["x"], h[ident]["y"], h[ident].get("heading", 0.0)) for h in history if ident in h]
        r = float(first[ident].get("radius", 0.15))
        for x, y in _spaced(points, r):
            ax.add_patch(Circle((x, y), r, fill=False, edgecolor=ROBOT_COLOUR, linewidth=0.8, zorder=3))
        for x, y, heading in (points[0], points[-1]):
            h = math.radians(heading)
            ax.plot(
                [x, x + 1.6 * r * math.cos(h)],
                [y, y + 1.6 * r * math.sin(h)],
                color=ROBOT_COLOUR,
                linewidth=1.2,
                zorder=3,
            )
        x0, y0, _ = points[0]
        ax.annotate(
            str(ident),
            (x0, y0 - r),
            xytext=(0, -3),
            textcoords="offset points",
            ha="center",
            va="top",
            fontsize=9,
            color=ROBOT_COLOUR,
            zorder=4,
        )
    return fig


def _spaced(points: list[tuple[float, float, float]], spacing: float) -> list[tuple[float, float]]:
    """The first and last position, and one whenever the robot has moved `spacing`."""
    if not points:
        return []
    out = [points[0][:2]]
    for x, y, _ in points[1:]:
        lx, ly = out[-1]
        if math.hypot(x - lx, y - ly) >= spacing:
            out.append((x, y))
    if out[-1] != points[-1][:2]:
        out.append(points[-1][:2])
    return out


# ---------------------------------------------------------------- process worlds


def _series(history: list[dict], title: str):
    from matplotlib.figure import Figure

    entities: dict[str, list[str]] = {}
    for h in history:
        for ident, attrs in h.items():
            names = entities.setdefault(ident, [])
            for attr, v in attrs.items():
                if _numeric(v) and attr not in names:
                    names.append(attr)
    shown = [(i, names) for i, names in entities.items() if names and _varies(history, i, names)]
    if not shown:  # nothing changes: still show every entity with numbers
        shown = [(i, names) for i, names in entities.items() if names]
    rows = max(1, len(shown))
    fig = Figure(figsize=(7.0, 2.2 * rows + 0.6))
    if title:
        fig.suptitle(title, fontsize=10)
    axes = [fig.add_subplot(rows, 1, k + 1) for k in range(rows)]
    for ax, (ident, names) in zip(axes, shown, strict=False):
        for attr in names:
            xs = [k for k, h in enumerate(history) if _numeric(h.get(ident, {}).get(attr))]
            ys = [float(history[k][ident][attr]) for k in xs]
            ax.plot(xs, ys, label=attr, linewidth=1.2)
        ax.set_ylabel(str(ident))
        ax.grid(True, color="#e6e6e6", linewidth=0.6)
        ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("cycle")
    fig.tight_layout()
    return fig


def _numeric(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _varies(history: list[dict], ident: str, names: list[str]) -> bool:
    for attr in names:
        values = {h.get(ident, {}).get(attr) for h in history}
        if len(values) > 1:
            return True
    return False


def _title(session, cycles: int) -> str:
    scenario = getattr(session, "scenario", None)
    name = getattr(scenario, "name", "")
    text = f"scenario {name}" if name else ""
    return f"{text}, {cycles} cycles" if text and cycles > 0 else text


def _str_keys(truth: dict) -> dict:
    return {str(k): dict(v) for k, v in truth.items()}
