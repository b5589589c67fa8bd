"""Explanation tools: the event bus, trace header and levels, stop causes (controls that
cancel), `pug explain`, and the console's watch levels and summary."""

from __future__ import annotations

import gzip
import hashlib
import json
from pathlib import Path

import pytest
from conftest import ROVER_SKILLS, SCENARIOS
from hypothesis import given
from hypothesis import strategies as st

from pug.events import PLAN, Bus, Recorder
from pug.stops import CANCEL_CYCLES, CANCEL_RATIO, cancelling
from pug.trace import read_records

HERE = Path(__file__).parent
CANCEL = HERE / "explain" / "cancel.pug"


def straight_at(write, skill: str, objects: str, goal: str):
    """A scenario file: the rover kb, one skill driving ^move-rate + toward `goal`'s object."""
    return write(
        f"{skill[:20]}.pug",
        f"""
        (include "{SCENARIOS.parent / "kb" / "rover.pug"}")
        (skill ({skill} ?r ?o)
          :elements ((robot ^id ?r) (object ^id ?o))
          :control ((robot ^id ?r ^move-rate +))
          :target (robot-at ^id (?r ?o)))
        (scenario straight
          :world rover2d
          :entities ((robot ^id R1 ^x 2.0 ^y 5.0 ^heading 0.0 ^radius 0.15 ^fuel 50.0) {objects})
          :goals ((robot-at ^id {goal}))
          :max-cycles 40)
        """,
    )


def kinds(rows):
    return [r["type"] for r in rows]


@pytest.fixture(scope="module")
def demo_plans(tmp_path_factory):
    """The obstacle demo (learning from scratch) traced at level plans."""
    from click.testing import CliRunner

    from pug.cli import main

    trace = tmp_path_factory.mktemp("demo") / "demo.jsonl"
    ran = CliRunner().invoke(main, ["run", "-q", "--trace", str(trace), "--trace-level", "plans"])
    assert ran.exit_code == 0, ran.output
    return trace


# ---------------------------------------------------------------- the bus


def test_bus_delivers_only_what_is_subscribed_and_says_what_is_wanted():
    bus = Bus()
    everything, story = Recorder(), Recorder()
    bus.subscribe(everything, exclude=[PLAN])
    bus.subscribe(story, ["learned"])
    assert bus.wants("cycle") and not bus.wants(PLAN)
    bus.emit("cycle", cycle=0)
    bus.emit("learned", cycle=0, name="s")
    bus.emit(PLAN, cycle=0)
    assert kinds(everything.records) == ["cycle", "learned"]
    assert story.records == [{"type": "learned", "cycle": 0, "name": "s"}]
    assert not Bus().wants("cycle")


def test_a_run_nobody_listens_to_builds_no_records(monkeypatch):
    """Sweeps run with no trace: the agent must not build cycle records for nobody."""
    from pug.agent import Agent
    from pug.session import make_session

    built = []
    monkeypatch.setattr(Agent, "_emit_plan", lambda self, *a: built.append("plan"))
    session = make_session(SCENARIOS / "approach.pug", [ROVER_SKILLS], learn=False, max_cycles=5)
    emitted = []
    real = session.agent.bus.emit
    session.agent.bus.emit = lambda kind, **f: (emitted.append(kind), real(kind, **f))
    session.agent.run()
    assert "cycle" not in emitted and "header" not in emitted and built == []


# ---------------------------------------------------------------- header, levels, .gz


def test_header_names_the_knowledge_with_hashes_and_the_options(pug_cli, tmp_path):
    trace = tmp_path / "t.jsonl"
    ran = pug_cli(
        "run", SCENARIOS / "approach.pug", "--kb", ROVER_SKILLS, "--no-learn", "-q", "--trace", trace, "--max-cycles", 9
    )
    assert ran.code == 1
    rows = read_records(trace)
    header = rows[0]
    assert header["type"] == "header" and header["scenario"] == "approach" and header["world"] == "rover2d"
    assert header["pug_version"] and header["trace_level"] == "cycles" and "seed" in header
    assert header["options"]["learn"] is False and header["options"]["max_cycles"] == 9
    files = {Path(k["file"]).name: k["sha256"] for k in header["knowledge"]}
    for path in (SCENARIOS / "approach.pug", ROVER_SKILLS):
        assert files[path.name] == hashlib.sha256(path.read_text(encoding="utf-8").encode()).hexdigest()
    assert "rover.pug" in files
    assert PLAN not in kinds(rows) and "simulation" not in kinds(rows)
    cycle = next(r for r in rows if r["type"] == "cycle")
    assert all("utility" in b for b in cycle["beliefs"])
    assert cycle["goals"] == [{"goal": "(robot-at ^id (R1 O1))", "veracity": pytest.approx(0.755)}]
    assert kinds(rows)[-2:] == ["stop", "summary"]


def test_levels_add_plans_then_simulated_states_and_gz_is_compressed(pug_cli, tmp_path):
    out = {}
    for level in ("plans", "simulation"):
        trace = tmp_path / f"{level}.jsonl.gz"
        ran = pug_cli(
            "run",
            SCENARIOS / "avoid-obstacles.pug",
            "--kb",
            ROVER_SKILLS,
            "--no-learn",
            "-q",
            "--max-cycles",
            30,
            "--trace",
            trace,
            "--trace-level",
            level,
        )
        assert ran.code == 1
        assert trace.read_bytes()[:2] == b"\x1f\x8b"
        with gzip.open(trace, "rt", encoding="utf-8") as fh:
            assert json.loads(fh.readline())["trace_level"] == level
        out[level] = read_records(trace)
    plans = [r for r in out["plans"] if r["type"] == PLAN]
    assert len(plans) == 30  # one a planning cycle
    assert "simulation" not in kinds(out["plans"])
    searched = [p for p in plans if p["mode"] == "search"]
    assert searched, "the obstacle on the line is avoided by a motion-plan search"
    p = max(searched, key=lambda p: len(p["candidates"]))
    assert len(p["candidates"]) >= 2 and sum(c["chosen"] for c in p["candidates"]) == 1
    assert any(c["negatives"] for c in p["candidates"])  # the straight line was predicted to collide
    chosen = next(c for c in p["candidates"] if c["chosen"])
    assert chosen["intentions"] == p["chosen"] and chosen["value"] == max(c["value"] for c in p["candidates"])
    tree = p["tree"][0]
    assert tree["goal"] == "(robot-at ^id (R1 O4))" and tree["options"]
    assert all({"intention", "affordance", "state", "why"} <= set(o) for o in tree["options"])
    sims = [r for r in out["simulation"] if r["type"] == "simulation"]
    assert len(sims) == 30
    states = sims[p["cycle"]]["candidates"][0]["states"]
    assert states and "R1" in states[0]["entities"] and "utility" in states[0]


# ---------------------------------------------------------------- stops


@given(
    st.lists(st.tuples(st.sampled_from(["a", "b", "c"]), st.floats(-10, 10, allow_nan=False)), min_size=0, max_size=4)
)
def test_cancelling_means_opposite_signs_that_take_away_most_of_each_other(parts):
    found = cancelling({("R1", "turn-rate"): parts})
    values = [v for _i, v in parts]
    if found:
        assert any(v > 0 for v in values) and any(v < 0 for v in values)
        assert abs(sum(values)) <= CANCEL_RATIO * max(abs(v) for v in values)
    elif values and any(v > 1e-9 for v in values) and any(v < -1e-9 for v in values):
        assert abs(sum(values)) > CANCEL_RATIO * max(abs(v) for v in values)


def _watch(cycles, *, turn=0.0, progress=lambda c: 1.0):
    """Feed a StopWatch `cycles` cycles of two moves that cancel; the stop (or None)."""
    from pug.stops import StopWatch

    watch = StopWatch()
    parts = {("R1", "move-rate"): [("(a)", 0.05), ("(b)", -0.04)]}
    for c in range(cycles):
        controls = {("R1", "move-rate"): 0.01, ("R1", "turn-rate"): turn}
        stop, _notices = watch.observe(c, ["(a)", "(b)"], controls, parts, lambda c=c: progress(c), {"R1": {"x": c}})
        if stop is not None:
            return c, stop
    return None


def test_cancelling_stops_only_when_nothing_else_moves():
    cycle, stop = _watch(50)
    assert cycle == CANCEL_CYCLES - 1 and stop.cause["kind"] == "cancel" and stop.cause["since"] == 0
    assert _watch(50, turn=1.5) is None  # a turn while the moves cancel: progress of another kind
    assert _watch(50, progress=lambda c: 0.5 + 0.001 * c) is None  # the goals still creep on
    assert _watch(50, progress=lambda c: 0.5 - 0.001 * c) is None  # or fall: the planner will react


def test_cancelling_controls_stop_the_run_within_a_few_cycles_and_are_named(pug_cli, tmp_path):
    trace = tmp_path / "t.jsonl"
    ran = pug_cli("run", CANCEL, "--no-learn", "--trace", trace, "--trace-level", "plans")
    assert ran.code == 1
    rows = read_records(trace)
    summary = rows[-1]
    assert summary["cycles"] < CANCEL_CYCLES + 5  # not after hundreds of cycles
    assert summary["reason"].startswith("stuck: controls cancel")
    stop = rows[-2]
    assert stop["type"] == "stop" and stop["cause"]["kind"] == "cancel"
    assert stop["cause"]["attribute"] == "move-rate" and stop["cause"]["since"] == 0
    assert {c["intention"] for c in stop["cause"]["contributions"]} == {"(advance-to R1 O1)", "(back-to R1 O2)"}
    assert "controls cancel R1 ^move-rate" in ran.stdout  # told in the story as it happens

    explained = pug_cli("explain", trace, "--at-stop")
    assert explained.code == 0
    out = explained.stdout
    assert "why the run stopped at cycle" in out
    cause = next(line for line in out.splitlines() if "cancel since cycle 0" in line and "^move-rate" in line)
    assert "(advance-to R1 O1) +" in cause and "(back-to R1 O2) -" in cause
    assert "serve different goals" in out
    assert "R1 ^move-rate = " in out and "set by (advance-to R1 O1)" in out


def test_a_stuck_run_says_what_is_missing(pug_cli, tmp_path):
    """With no skills at all nothing runs: stuck, and explain names the goal with no skill."""
    trace = tmp_path / "t.jsonl"
    ran = pug_cli("run", SCENARIOS / "approach.pug", "--no-learn", "-q", "--trace", trace)
    assert ran.code == 1
    assert read_records(trace)[-1]["reason"] == "stuck: no intention runs"
    out = pug_cli("explain", trace).stdout
    assert "no skill for (robot-at ^id (R1 O1)) (task-planning) since cycle 0" in out


def test_explain_hints_at_the_threshold_when_a_goal_creeps_toward_it(pug_cli, tmp_path):
    trace = tmp_path / "t.jsonl"
    pug_cli(
        "run",
        SCENARIOS / "approach.pug",
        "--kb",
        ROVER_SKILLS,
        "--no-learn",
        "-q",
        "--trace",
        trace,
        "--max-cycles",
        150,
    )
    out = pug_cli("explain", trace, "--at-stop").stdout
    line = next(line for line in out.splitlines() if line.strip().startswith("goal (robot-at ^id (R1 O1)) at 0.9"))
    assert "< threshold 0.99" in line and ":threshold" in line and "slows as it nears" in line


# ---------------------------------------------------------------- explain at a cycle


def test_explain_cycle_10_of_the_obstacle_demo_lists_candidates_and_the_chosen_set(pug_cli, demo_plans):
    ran = pug_cli("explain", demo_plans, "--cycle", 10)
    assert ran.code == 0, ran.stderr
    out = ran.stdout
    assert "cycle 10" in out and "goal tree (task plan, §3.3)" in out
    assert "(robot-at ^id (R1 O4))" in out and "affordance" in out and "[run]" in out
    lines = out.splitlines()
    cands = [line for line in lines if line.lstrip().startswith(("* value", "value "))]
    assert len(cands) >= 2 and all("utility" in line for line in cands)
    assert any("predicts (robot-colliding ^id (R1 O1))" in line for line in cands)
    chosen = [line for line in lines if line.strip().startswith("chosen")]
    assert chosen and "(move-plus-to-robot-at R1 O4)" in chosen[-1]
    assert "beliefs (veracity, utility)" in out and "controls" in out and "set by" in out


def test_explain_of_a_cycles_trace_says_where_plans_are(pug_cli, tmp_path):
    trace = tmp_path / "t.jsonl"
    pug_cli("run", SCENARIOS / "approach.pug", "--kb", ROVER_SKILLS, "--no-learn", "-q", "--trace", trace)
    out = pug_cli("explain", trace, "--cycle", 3).stdout
    assert "--trace-level plans" in out and "running: (move-to R1 O1)" in out


@pytest.mark.parametrize(
    ("content", "args", "message"),
    [
        (None, (), "cannot read trace"),
        ("not json\n", (), "line 1 is not JSON"),
        ('{"type": "summary"}\n', (), "holds no cycle records"),
        ('{"type": "cycle", "cycle": 0, "entities": {}}\n', ("--cycle", "5"), "has no cycle 5"),
    ],
)
def test_explain_errors_are_one_plain_line(pug_cli, tmp_path, content, args, message):
    trace = tmp_path / "t.jsonl"
    if content is not None:
        trace.write_text(content, encoding="utf-8")
    ran = pug_cli("explain", trace, *args)
    assert ran.code == 2
    assert message in ran.stderr and "Traceback" not in ran.stderr and len(ran.stderr.strip().splitlines()) == 1


# ---------------------------------------------------------------- console


def test_summary_shows_the_threshold_and_leaves_out_what_the_world_lacks(pug_cli):
    ran = pug_cli("run", SCENARIOS / "cart.pug", "--kb", SCENARIOS.parent / "kb" / "cart-skills.pug", "--no-learn")
    assert ran.code == 0
    assert "≥ 0.99 ✓" in ran.stdout
    assert "collisions" not in ran.stdout  # a process world has no geometry
    ran = pug_cli("run", SCENARIOS / "approach.pug", "--kb", ROVER_SKILLS, "--no-learn", "--max-cycles", 3)
    assert "< 0.99 ✗" in ran.stdout and "collisions" in ran.stdout


def test_long_names_are_never_folded(pug_cli, write):
    """Learned names run long; in a table they stay on one line when stdout is not a terminal."""
    name = "drive-straight-ahead-toward-the-target-until-it-is-reached-at-last-and-then-some"
    scenario = straight_at(write, name, "(object ^id O1 ^type target ^x 5.0 ^y 5.0 ^radius 0.4)", "(R1 O1)")
    ran = pug_cli("run", scenario, "--no-learn", "--max-cycles", 3)
    row = next(line for line in ran.stdout.splitlines() if "intentions used" in line)
    assert name in row


def test_watch_levels(pug_cli):
    args = ("run", SCENARIOS / "turn-and-approach.pug", "--kb", ROVER_SKILLS, "--no-learn", "--max-cycles", 3)
    v = pug_cli(*args, "-v").stdout
    vv = pug_cli(*args, "-vv").stdout
    assert "intentions (turn-right-to R1 O1) | controls R1^turn-rate=+5" in v
    assert "AND" not in v and "beliefs" not in v
    assert "AND (turn-right-to R1 O1)" in vv and "beliefs (robot-at ^id (R1 O1))=" in vv


def test_collisions_are_in_the_story(pug_cli, write):
    """A robot started touching an obstacle and driven on into it (the motion planner
    vetoes only a contact it would newly make; this one is there from the start)."""
    obstacle = "(object ^id O1 ^type obstacle ^x 2.44 ^y 5.0 ^radius 0.3)"
    scenario = straight_at(
        write, "drive", obstacle + " (object ^id O2 ^type target ^x 6.0 ^y 5.0 ^radius 0.4)", "(R1 O2)"
    )
    ran = pug_cli("run", scenario, "--no-learn")
    assert "collision R1 touches O1" in ran.stdout


# ---------------------------------------------------------------- --plot


def test_plot_titles_the_outcome_and_shows_veracities_controls_and_who_ran(pug_cli, tmp_path):
    plot = tmp_path / "p.svg"
    ran = pug_cli("run", CANCEL, "--no-learn", "-q", "--plot", plot)
    assert ran.code == 1
    svg = plot.read_text(encoding="utf-8")  # matplotlib keeps each text as a comment
    assert "NOT achieved: stuck: controls cancel" in svg
    for text in ("goal (robot-at ^id (R1 O1))", "threshold 0.99", "R1 ^move-rate", "ran"):
        assert text in svg, text
    assert "(advance-to R1 O1)" in svg and "(back-to R1 O2)" in svg  # a strip each


def test_a_long_runs_plot_gives_every_intention_its_row_and_its_legend_entry_room():
    """A run that planned dozens of intentions (a corridor's detours): the figure grows
    so each gets a row of the 'ran' strip, and the legend of their affordances moves
    below the world's map instead of covering the veracity panel."""
    from pug.plot import LEGEND_INSIDE, Timeline, plot_history

    names = [f"(skill-{k} R1 O{k})" for k in range(30)]
    records = [{"type": "header", "options": {"threshold": 0.99}}]
    for c in range(60):
        records.append(
            {
                "type": "cycle",
                "cycle": c,
                "entities": {"R1": {"x": 1.0 + 0.05 * c, "y": 2.0, "heading": 0.0, "radius": 0.15}},
                "goals": [{"goal": "(robot-at ^id (R1 T))", "veracity": c / 60}],
                "affordances": {n: 0.5 for n in names[c // 2 : c // 2 + 3]},
                "intentions": names[c // 2 : c // 2 + 2],
                "controls": {"R1": {"move-rate": 0.1}},
            }
        )
    t = Timeline.of(records)
    fig = plot_history(t.history, title="long", world="rover2d", timeline=t)
    assert fig.get_figheight() > 6.6
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert len(legends) == 1 and len(legends[0].get_texts()) == 1 + 30 + 1 > LEGEND_INSIDE
    veracity = next(ax for ax in fig.axes if ax.get_ylabel() == "veracity")
    assert veracity.get_legend() is None
    strip = next(ax for ax in fig.axes if ax.get_ylabel() == "ran")
    assert {text.get_text() for text in strip.texts} == set(names)


def test_plot_of_a_process_world_shows_every_entity(pug_cli, tmp_path):
    plot = tmp_path / "c.svg"
    ran = pug_cli("run", SCENARIOS / "cart.pug", "-q", "--plot", plot)
    assert ran.code == 0
    svg = plot.read_text(encoding="utf-8")
    assert "achieved in" in svg and "NOT" not in svg
    assert "M1" in svg  # the marker never moves, yet it is drawn
    assert "C1 ^force" in svg and "affordance (force-plus-to-cart-at C1 M1)" in svg


def test_explain_names_an_affordance_that_fell_to_zero(pug_cli, tmp_path):
    """From the records alone: an intention stopped by its affordance and never restarted."""
    rows = [
        {"type": "header", "scenario": "s", "world": "process", "options": {"threshold": 0.99}},
        *(
            {"type": "cycle", "cycle": c, "entities": {}, "controls": {}, "intentions": [], "beliefs": [], "goals": []}
            for c in range(30)
        ),
        {"type": "intention-started", "cycle": 0, "intention": "(push C1)", "reason": "affordance 0.500 > 0"},
        {"type": "intention-stopped", "cycle": 4, "intention": "(push C1)", "reason": "affordance fell to 0"},
        {
            "type": "stop",
            "cycle": 29,
            "achieved": False,
            "reason": "stuck: no intention runs",
            "cause": {"kind": "idle", "why": "no intention runs", "since": 5},
        },
        {"type": "summary", "achieved": False, "cycles": 29, "collisions": 0, "reason": "stuck: no intention runs"},
    ]
    trace = tmp_path / "t.jsonl"
    trace.write_text("".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")
    out = pug_cli("explain", trace).stdout
    assert "no intention runs since cycle 5" in out
    assert "the affordance of (push C1) fell to 0 at cycle 4" in out


def test_a_record_missing_its_contract_fields_is_a_user_error_not_a_traceback(pug_cli, tmp_path):
    trace = tmp_path / "bad.jsonl"
    trace.write_text('{"type": "cycle", "controls": {}}\n', encoding="utf-8")
    for args in (("explain", trace), ("view", trace, "-o", tmp_path / "v.html")):
        r = pug_cli(*args)
        assert r.code == 2
        assert "line 1, a cycle record, lacks cycle, entities" in r.stderr
        assert "Traceback" not in r.stderr
