"""`pug run` end to end: the paper's first two scenarios with the hand-written Table 2
skills, the trace (CONTRACT §5), plots, the all-.pug cart domain in the process world,
PUG/U skills, determinism, and the runtime-error path."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
from conftest import ROVER, ROVER_SKILLS, SCENARIOS

from pug.worlds.rover2d import wrap180


def records(path):
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]


def cycles(rows):
    return [r for r in rows if r["type"] == "cycle"]


def run_rover(pug_cli, tmp_path, name, *extra, plot="a.png"):
    trace = tmp_path / "t.jsonl"
    ran = pug_cli(
        "run",
        SCENARIOS / f"{name}.pug",
        "--kb",
        ROVER_SKILLS,
        "--no-learn",
        "--trace",
        trace,
        "--plot",
        tmp_path / plot,
        *extra,
    )
    return ran, records(trace)


def check_limits(rows):
    cs = cycles(rows)
    assert len(cs) > 10
    for before, after in zip(cs, cs[1:], strict=False):
        r0, r1 = before["entities"]["R1"], after["entities"]["R1"]
        assert math.hypot(r1["x"] - r0["x"], r1["y"] - r0["y"]) <= 0.1 + 1e-9
        assert abs(wrap180(r1["heading"] - r0["heading"])) <= 5.0 + 1e-9
        for attr in ("x", "y", "heading", "radius"):
            assert attr in r0
    return cs


def final_distance(cs, a="R1", b="O1"):
    e = cs[-1]["entities"]
    return math.hypot(e[a]["x"] - e[b]["x"], e[a]["y"] - e[b]["y"])


@pytest.mark.parametrize("name", ["approach", "turn-and-approach"])
def test_scenario_runs_with_hand_skills(pug_cli, tmp_path, name):
    ran, rows = run_rover(pug_cli, tmp_path, name)
    assert ran.code == 0, ran.stderr
    cs = check_limits(rows)
    assert final_distance(cs) <= 0.65
    summary = rows[-1]
    assert summary["type"] == "summary" and summary["achieved"] is True
    assert summary["cycles"] == cs[-1]["cycle"] and summary["collisions"] == 0
    assert summary["learned"] == {"skills": [], "concepts": []}
    png = (tmp_path / "a.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 5000
    started = [r["intention"] for r in rows if r["type"] == "intention-started"]
    assert "(move-to R1 O1)" in started
    for c in cs:
        assert isinstance(c["intentions"], list) and isinstance(c["beliefs"], list)
        assert all(0.0 <= b["veracity"] <= 1.0 for b in c["beliefs"])


def test_turn_and_approach_turns_and_moves_in_parallel(pug_cli, tmp_path):
    ran, rows = run_rover(pug_cli, tmp_path, "turn-and-approach", plot="b.svg")
    assert ran.code == 0
    cs = cycles(rows)
    both = [
        c
        for c in cs
        if c["controls"].get("R1", {}).get("turn-rate", 0.0) != 0.0 and c["controls"]["R1"].get("move-rate", 0.0) != 0.0
    ]
    assert len(both) > 10
    assert sorted(both[0]["intentions"]) == ["(move-to R1 O1)", "(turn-right-to R1 O1)"]
    # cycle 0: move-to's affordance is 0, so only the turn runs (§3.3)
    assert cs[0]["intentions"] == ["(turn-right-to R1 O1)"]
    assert (tmp_path / "b.svg").read_text(encoding="utf-8").lstrip().startswith("<?xml")


def test_runs_are_deterministic(pug_cli, tmp_path):
    outputs = []
    for k in range(2):
        trace = tmp_path / f"t{k}.jsonl"
        ran = pug_cli(
            "run", SCENARIOS / "turn-and-approach.pug", "--kb", ROVER_SKILLS, "--no-learn", "-q", "--trace", trace
        )
        assert ran.code == 0
        outputs.append(trace.read_bytes())
    assert outputs[0] == outputs[1]


def test_quiet_prints_nothing(pug_cli):
    ran = pug_cli("run", SCENARIOS / "approach.pug", "--kb", ROVER_SKILLS, "--no-learn", "-q")
    assert ran.code == 0 and ran.stdout == "" and ran.stderr == ""


def test_summary_table_and_verbose_lines(pug_cli):
    ran = pug_cli(
        "run", SCENARIOS / "turn-and-approach.pug", "--kb", ROVER_SKILLS, "--no-learn", "-v", "--max-cycles", "3"
    )
    assert ran.code == 1  # cycle limit
    out = ran.stdout
    assert "scenario turn-and-approach" in out and "cycle limit" in out
    assert "(robot-at ^id (R1 O1))" in out and "intentions used" in out and "fuel left" in out
    lines = [line for line in out.splitlines() if "intentions" in line and "controls" in line]
    assert len(lines) == 3
    assert "R1^turn-rate=+5" in lines[0] and "(turn-right-to R1 O1)" in lines[0]


def test_cycle_limit_exits_1(pug_cli, tmp_path):
    ran, rows = run_rover(pug_cli, tmp_path, "approach", "--max-cycles", "5")
    assert ran.code == 1
    assert rows[-1]["achieved"] is False and rows[-1]["cycles"] == 5


CART_SKILLS = SCENARIOS.parent / "kb" / "cart-skills.pug"


@pytest.mark.parametrize(("start", "skill"), [(1.0, "push-forward"), (9.0, "push-back")])
def test_cart_domain_reaches_its_goal_in_the_process_world(pug_cli, tmp_path, start, skill):
    scenario = tmp_path / "cart.pug"
    text = (SCENARIOS / "cart.pug").read_text(encoding="utf-8")
    text = text.replace('"../kb/cart.pug"', json.dumps(str(SCENARIOS.parent / "kb" / "cart.pug")))
    scenario.write_text(text.replace("^position 1.0", f"^position {start}"), encoding="utf-8")
    trace = tmp_path / "cart.jsonl"
    ran = pug_cli("run", scenario, "--kb", CART_SKILLS, "--no-learn", "--trace", trace, "--plot", tmp_path / "c.png")
    assert ran.code == 0, ran.stderr
    rows = records(trace)
    cs = cycles(rows)
    assert rows[-1]["achieved"] is True
    last = cs[-1]["entities"]
    assert abs(last["C1"]["position"] - last["M1"]["position"]) < 0.1
    assert last["C1"]["battery"] < 10.0
    assert all(abs(c["controls"].get("C1", {}).get("force", 0.0)) <= 1.0 for c in cs)
    assert {i for c in cs for i in c["intentions"]} == {f"({skill} C1 M1)"}
    assert (tmp_path / "c.png").read_bytes().startswith(b"\x89PNG")


def test_cart_without_skills_is_not_achieved_without_learning(pug_cli):
    ran = pug_cli("run", SCENARIOS / "cart.pug", "--no-learn", "-q")
    assert ran.code == 1


def test_cart_skills_are_learned_from_the_pug_domain(pug_cli, tmp_path):
    trace = tmp_path / "cart.jsonl"
    ran = pug_cli("run", SCENARIOS / "cart.pug", "-q", "--trace", trace)
    assert ran.code == 0, ran.stderr
    rows = records(trace)
    assert rows[-1]["achieved"] is True
    assert rows[-1]["learned"]["skills"] and rows[-1]["learned"]["concepts"]


def test_pug_u_skill_runs_beside_qualitative_ones(pug_cli, write, tmp_path):
    """Table 1 (b)'s numeric control with $MISMATCH, served by a qualitative turn skill."""
    kb = write(
        "pugu.pug",
        f"""
        (include "{ROVER}")
        (concept (affords-move-to ^id (?r ?o))
          :elements ((robot ^id ?r) (object ^id ?o ^distance ?d ^angle ?a))
          :binds ((?u (- 0.0 (*dd ?d ?a 0.1))))
          :veracity (cond ((<= ?u 0.0) 0.0) ((>= ?u 0.1) 1.0) (t (/ ?u 0.1))))
        (concept (affords-turn-right-to ^id (?r ?o))
          :elements ((robot ^id ?r) (object ^id ?o ^angle ?a))
          :veracity (cond ((<= ?a 0.0) 0.0) ((>= ?a 5.0) 1.0) (t (/ ?a 5.0))))
        (skill (move-to ?r ?o)
          :elements ((robot ^id ?r) (object ^id ?o))
          :conditions ((affords-move-to ^id (?r ?o)))
          :control ((robot ^id ?r ^move-rate (* 0.5 $MISMATCH)))
          :target (robot-at ^id (?r ?o)))
        (skill (turn-right-to ?r ?o)
          :elements ((robot ^id ?r) (object ^id ?o))
          :conditions ((affords-turn-right-to ^id (?r ?o)))
          :control ((robot ^id ?r ^turn-rate +))
          :target (affords-move-to ^id (?r ?o)))
        """,
    )
    trace = tmp_path / "t.jsonl"
    ran = pug_cli("run", SCENARIOS / "turn-and-approach.pug", "--kb", kb, "--no-learn", "-q", "--trace", trace)
    assert ran.code == 0, ran.stderr
    cs = check_limits(records(trace))
    assert final_distance(cs) <= 0.65
    moves = [c["controls"]["R1"]["move-rate"] for c in cs if "move-rate" in c["controls"].get("R1", {})]
    assert max(moves) == pytest.approx(0.1)  # 0.5 x mismatch, clamped at the maximum


BAD = """\
(include "{rover}")

(concept (ratio ^id (?r ?o))
  :elements ((robot ^id ?r ^radius ?rr) (object ^id ?o ^distance ?d))
  :veracity (/ 1.0 (- ?rr 0.15)))

(scenario bad
  :world rover2d
  :entities ((robot ^id R1 ^x 2.0 ^y 5.0 ^heading 0.0 ^radius 0.15 ^fuel 50.0)
             (object ^id O1 ^type target ^x 5.0 ^y 5.0 ^radius 0.4))
  :goals ((robot-at ^id (R1 O1)) (ratio ^id (R1 O1))))
"""


def test_runtime_fault_in_a_veracity_is_a_user_error(tmp_path):
    path = tmp_path / "bad.pug"
    path.write_text(BAD.format(rover=ROVER), encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, "-m", "pug.cli", "run", str(path), "--no-learn"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=60,
    )
    assert proc.returncode == 2
    err = proc.stderr
    assert "Traceback" not in err
    first = err.splitlines()[0]
    assert first.startswith(f"{path.name}:5:13: error: division by zero") or first.startswith(
        f"{path}:5:13: error: division by zero"
    )
    assert "?rr=0.15" in first and "?r=R1" in first and "?o=O1" in first
    lines = err.splitlines()
    assert lines[1].strip() == ":veracity (/ 1.0 (- ?rr 0.15)))"
    assert lines[2].strip() == "^"


@pytest.mark.parametrize(
    ("name", "message"), [("a.jpg", "must end in .png or .svg"), ("missing/a.png", "no such directory")]
)
def test_bad_plot_path_is_a_user_error(pug_cli, tmp_path, name, message):
    ran = pug_cli(
        "run",
        SCENARIOS / "approach.pug",
        "--kb",
        ROVER_SKILLS,
        "--no-learn",
        "-q",
        "--max-cycles",
        "2",
        "--plot",
        tmp_path / name,
    )
    assert ran.code == 2
    assert "error: cannot" in ran.stderr and message in ran.stderr


def test_plot_from_a_trace_when_no_history_is_kept(pug_cli, tmp_path):
    """plot_run falls back to the trace file; a process world's run plots as series."""
    from types import SimpleNamespace

    from pug.plot import plot_run

    trace = tmp_path / "t.jsonl"
    assert (
        pug_cli("run", SCENARIOS / "approach.pug", "--kb", ROVER_SKILLS, "--no-learn", "-q", "--trace", trace).code == 0
    )
    session = SimpleNamespace(scenario=SimpleNamespace(name="approach", world="rover2d"), agent=SimpleNamespace())
    plot_run(session, tmp_path / "p.svg", trace)
    svg = (tmp_path / "p.svg").read_text(encoding="utf-8")
    assert "<svg" in svg and "O1" in svg
    session.scenario.world = "process"
    plot_run(session, tmp_path / "q.png", trace)
    assert (tmp_path / "q.png").stat().st_size > 5000
