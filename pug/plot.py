"""Drawing a run (`pug run --plot FILE.png|.svg`).

Two parts. The world, in the style of the paper's Figure 1: for worlds with positions
(rover2d) the 10 x 10 world, each target as a large filled circle and each obstacle as
a smaller filled circle (both at their true radii), the robot's trajectory as clear
circles of the robot's radius, one every time it has moved about a radius, collisions
as red crosses, and labels with the object ids; for worlds without positions
(process) every numeric attribute of every entity over the cycles, one panel an
entity. Then, over time (from the run's records: the event bus during `pug run`, or
a trace file): the goals' veracities (solid) and the planned intentions' affordances
(dashed) with the achievement threshold, each control attribute, and a strip per
intention showing the cycles it ran. The title says the outcome.

The trajectory comes, in order of preference, from the records, the agent's or the
world's `history` (a list of per-cycle `truth()` dicts), or the trace file.
Matplotlib's object API is used with the Agg canvas, so no display is needed and no
global backend is changed.
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass, field
from pathlib import Path

from pug.errors import PugError
from pug.trace import read_records

FORMATS = ("png", "svg", "pdf")
# the records a plot is drawn from (pug.events kinds)
PLOTTED = ("header", "cycle", "intention-started", "intention-stopped", "collision", "stop", "summary")
WORLD_SIZE = 10.0
TARGET_COLOUR = "#2b6a3a"
OBSTACLE_COLOUR = "#8c2d2d"
OTHER_COLOUR = "#777777"
ROBOT_COLOUR = "#1f4e9c"
COLLISION_COLOUR = "#d62728"
THRESHOLD_COLOUR = "#444444"
LEGEND_INSIDE = 14  # legend entries drawn inside the veracity panel; more go below the map
LEGEND_ROWS = 40  # entries a legend column holds
STRIP_ROWS = 8  # intentions in the 'ran' strip at full spacing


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
    """Draw the run of `session` to `path` (.png, .svg or .pdf), over time too when the
    run's records (or a trace file) are at hand."""
    fmt = check_plot_path(path)
    path = Path(path)
    if records is None and trace_path is not None:
        records = read_records(trace_path)
    timeline = Timeline.of(records) if records else None
    history = timeline.history if timeline and timeline.history else run_history(session, None)
    world = getattr(getattr(session, "scenario", None), "world", None)
    title = _title(session, timeline, len(history) - 1)
    fig = plot_history(history, title=title, world=world, timeline=timeline)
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
        history = Timeline.of(read_records(trace_path)).history
        if history:
            return history
    world = getattr(agent, "world", None)
    return [_str_keys(world.truth())] if world is not None else []


@dataclass
class Timeline:
    """A run over time, gathered from its records."""

    cycles: list[int] = field(default_factory=list)
    history: list[dict] = field(default_factory=list)  # entities per cycle
    goals: dict[str, list[float]] = field(default_factory=dict)
    affordances: dict[str, list[float | None]] = field(default_factory=dict)
    controls: dict[str, list[float]] = field(default_factory=dict)  # "R1 ^turn-rate" -> values
    ran: dict[str, list[int]] = field(default_factory=dict)  # intention -> cycles it ran
    collisions: list[tuple[int, list]] = field(default_factory=list)
    threshold: float | None = None
    outcome: str | None = None

    @classmethod
    def of(cls, records: list[dict]) -> Timeline:
        t = cls()
        cycle_records = [r for r in records if r["type"] == "cycle"]
        for k, r in enumerate(cycle_records):
            t.cycles.append(r["cycle"])
            t.history.append(r.get("entities", {}))
            for g in r.get("goals", []):
                t.goals.setdefault(g["goal"], [math.nan] * k).append(g["veracity"])
            for name, a in r.get("affordances", {}).items():
                t.affordances.setdefault(name, [None] * k).append(a)
            for ident, attrs in r.get("controls", {}).items():
                for attr, v in attrs.items():
                    t.controls.setdefault(f"{ident} ^{attr}", [0.0] * k).append(v)
            for name in r.get("intentions", []):
                t.ran.setdefault(name, []).append(r["cycle"])
            for series, pad in ((t.goals, math.nan), (t.affordances, None), (t.controls, 0.0)):
                for values in series.values():
                    if len(values) < k + 1:
                        values.append(pad)
        for r in records:
            if r["type"] == "header":
                t.threshold = r.get("options", {}).get("threshold")
            elif r["type"] == "collision":
                t.collisions.append((r["cycle"], r["entities"]))
            elif r["type"] == "summary":
                t.outcome = outcome_text(r)
        return t


def outcome_text(summary: dict) -> str:
    n = summary.get("collisions", 0)
    crash = f", {n} collision{'s' if n != 1 else ''}" if n else ""
    if summary.get("achieved"):
        return f"achieved in {summary['cycles']} cycles{crash}"
    return f"NOT achieved: {summary.get('reason', '?')} (cycle {summary['cycles']}){crash}"


def plot_history(history: list[dict], *, title: str = "", world: str | None = None, timeline: Timeline | None = None):
    """A matplotlib Figure of the run (spatial if entities have x and y), with the
    panels over time when a timeline is given."""
    from matplotlib.figure import Figure

    spatial = world == "rover2d" or (
        world is None and history and any("x" in a and "y" in a for a in history[0].values())
    )
    entities = [] if spatial else _entity_series(history)
    over_time = _time_rows(timeline) if timeline is not None and timeline.cycles else []
    if spatial and not over_time:
        fig = Figure(figsize=(6.0, 6.0))
        _draw_world(fig.add_subplot(), history, title, [])
        return fig
    if spatial:
        # as tall as the panels need (a long run may have run dozens of intentions);
        # the world's map on the left, square, and below it a long legend
        height = max(6.6, sum(h for h, _ in over_time) + 0.8)
        fig = Figure(figsize=(13.0, height))
        outer = fig.add_gridspec(1, 2, width_ratios=(1.0, 1.15))
        left = outer[0, 0].subgridspec(2, 1, height_ratios=(5.8, max(0.01, height - 6.6)))
        right = outer[0, 1].subgridspec(len(over_time), 1, height_ratios=[h for h, _ in over_time])
        _draw_world(fig.add_subplot(left[0, 0]), history, "", timeline.collisions)
        axes = [fig.add_subplot(right[k, 0]) for k in range(len(over_time))]
        beside = fig.add_subplot(left[1, 0]) if height > 6.6 else None
    else:
        rows = [(1.6, None)] * max(1, len(entities)) + over_time
        fig = Figure(figsize=(8.0, sum(h for h, _ in rows) + 0.8))
        grid = fig.add_gridspec(len(rows), 1, height_ratios=[h for h, _ in rows])
        axes = [fig.add_subplot(grid[k, 0]) for k in range(len(rows))]
        _draw_series(axes[: max(1, len(entities))], history, entities)
        if over_time:
            for ax in axes[: max(1, len(entities))]:
                ax.set_xlim(timeline.cycles[0], max(timeline.cycles[-1], timeline.cycles[0] + 1))
                ax.tick_params(labelbottom=False)
        axes = axes[max(1, len(entities)) :]
    for ax, (_h, draw) in zip(axes, over_time, strict=True):
        draw(ax)
    if spatial and over_time:
        _legend_below_the_map(axes[0], beside)
    for ax in axes:
        ax.set_xlim(timeline.cycles[0], max(timeline.cycles[-1], timeline.cycles[0] + 1))  # one time axis
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    if over_time:
        axes[-1].set_xlabel("cycle")
    if title:
        fig.suptitle(textwrap.fill(title, 130 if spatial else 90), fontsize=10)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------- over time


def _time_rows(t: Timeline) -> list[tuple[float, object]]:
    """(relative height, draw function) for each panel over time."""
    colours = _colours(list(t.ran) + [a for a in t.affordances if a not in t.ran])
    xs = t.cycles
    rows = []

    def veracities(ax) -> None:
        for k, (goal, values) in enumerate(t.goals.items()):
            style = ("-", (0, (6, 2)), (0, (1, 1.5)))[k % 3]  # goals in black, told apart by the line
            ax.plot(xs, values, linewidth=1.6, color="black", linestyle=style, label=f"goal {goal}")
        for name, values in t.affordances.items():
            ys = [math.nan if v is None else v for v in values]
            ax.plot(xs, ys, linewidth=1.0, linestyle="--", color=colours[name], label=f"affordance {name}")
        if t.threshold is not None:
            ax.axhline(
                t.threshold, color=THRESHOLD_COLOUR, linestyle=":", linewidth=1.0, label=f"threshold {t.threshold:g}"
            )
        ax.set_ylim(-0.03, 1.03)
        ax.set_ylabel("veracity", fontsize=8)
        ax.grid(True, color="#e6e6e6", linewidth=0.6)
        ax.legend(loc="lower right", fontsize=6, ncol=1 + (entries - 1) // LEGEND_ROWS, framealpha=0.8)

    entries = len(t.goals) + len(t.affordances) + (t.threshold is not None)
    if t.goals or t.affordances:
        rows.append((2.2, veracities))
    for name, values in t.controls.items():

        def control(ax, name=name, values=values) -> None:
            ax.plot(xs, values, linewidth=1.1, color=ROBOT_COLOUR)
            ax.axhline(0.0, color="#999999", linewidth=0.6)
            ax.set_ylabel(name, fontsize=8)
            ax.grid(True, color="#e6e6e6", linewidth=0.6)

        rows.append((1.0, control))

    def strip(ax) -> None:
        names = list(t.ran)
        for k, name in enumerate(names):
            y = len(names) - 1 - k
            ax.broken_barh(_spans(t.ran[name]), (y - 0.35, 0.7), color=colours[name])
            ax.text(xs[0], y + 0.38, name, fontsize=6.5, va="bottom", ha="left")
        ax.set_ylim(-0.6, max(1, len(names)) + 0.2)
        ax.set_yticks([])
        ax.set_ylabel("ran", fontsize=8)

    n = max(1, len(t.ran))  # a row each, closer together past STRIP_ROWS
    rows.append((0.35 + 0.45 * min(n, STRIP_ROWS) + 0.22 * max(0, n - STRIP_ROWS), strip))
    return rows


def _legend_below_the_map(panel, space) -> None:
    """A legend too long for the veracity panel (a run that planned dozens of
    intentions) moves below the world's map, where the figure has room, in columns."""
    if space is not None:
        space.axis("off")
    legend = panel.get_legend()
    handles, labels = panel.get_legend_handles_labels()
    if legend is None or space is None or len(labels) <= LEGEND_INSIDE:
        return
    legend.remove()
    space.legend(
        handles, labels, loc="upper center", fontsize=6, ncol=1 + (len(labels) - 1) // LEGEND_ROWS, frameon=False
    )


def _spans(cycles: list[int]) -> list[tuple[int, int]]:
    """Consecutive cycles as (start, length) runs."""
    out: list[list[int]] = []
    for c in cycles:
        if out and c == out[-1][0] + out[-1][1]:
            out[-1][1] += 1
        else:
            out.append([c, 1])
    return [(a, n) for a, n in out]


def _colours(names: list[str]) -> dict[str, str]:
    from matplotlib import colormaps

    palette = colormaps["tab10"].colors
    return {name: palette[k % len(palette)] for k, name in enumerate(names)}


# ---------------------------------------------------------------- rover2d


def _draw_world(ax, history: list[dict], title: str, collisions: list):
    from matplotlib.patches import Circle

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
        return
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
    for cycle, pair in collisions:
        if 0 <= cycle < len(history):
            for ident in pair:
                at = history[cycle].get(str(ident), {})
                if str(ident) in robots and "x" in at:
                    ax.plot(at["x"], at["y"], marker="x", color=COLLISION_COLOUR, markersize=9, mew=2, zorder=5)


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


def _entity_series(history: list[dict]) -> list[tuple[str, list[str]]]:
    """Every entity with numeric attributes, and those attributes."""
    entities: dict[str, list[str]] = {}
    for h in history:
        for ident, attrs in h.items():
            names = entities.setdefault(ident, [])
            for attr, v in attrs.items():
                if _numeric(v) and attr not in names:
                    names.append(attr)
    return [(i, names) for i, names in entities.items() if names]


def _draw_series(axes, history: list[dict], shown: list[tuple[str, list[str]]]) -> None:
    for ax, (ident, names) in zip(axes, shown, strict=False):
        for attr in names:
            xs = [k for k, h in enumerate(history) if _numeric(h.get(ident, {}).get(attr))]
            ys = [float(history[k][ident][attr]) for k in xs]
            ax.plot(xs, ys, label=attr, linewidth=1.2)
        ax.set_ylabel(str(ident))
        ax.grid(True, color="#e6e6e6", linewidth=0.6)
        ax.legend(loc="best", fontsize=7)
    for ax in axes[len(shown) :]:
        ax.set_axis_off()


def _numeric(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _title(session, timeline: Timeline | None, cycles: int) -> str:
    scenario = getattr(session, "scenario", None)
    name = getattr(scenario, "name", "")
    text = f"scenario {name}" if name else "a run"
    outcome = timeline.outcome if timeline is not None else None
    result = getattr(getattr(session, "agent", None), "result", None)
    if outcome is None and result is not None:
        outcome = outcome_text(
            {
                "achieved": result.achieved,
                "cycles": result.cycles,
                "reason": result.reason,
                "collisions": result.collisions,
            }
        )
    if outcome:
        return f"{text} — {outcome}"
    return f"{text}, {cycles} cycles" if cycles > 0 else text


def _str_keys(truth: dict) -> dict:
    return {str(k): dict(v) for k, v in truth.items()}
