"""Sweeps (issue 6): scenario families, parallel and distributed runs."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import pytest
from click.testing import CliRunner

from pug.cli import main
from pug.expr import FunctionLibrary
from pug.families import Sampler
from pug.session import bundled, make_session
from pug.sweep import Spec, chunks, sweep
from pug.syntax.loader import load
from pug.syntax.printer import print_form

FAMILIES = bundled("scenarios/families")


def _family(name):
    kb = load([FAMILIES / f"{name}.pug"])
    return Sampler(next(iter(kb.families.values())), FunctionLibrary(kb.functions))


def test_an_instance_is_a_function_of_its_seed():
    sampler = _family("obstacles")
    assert sampler.instance(7) == sampler.instance(7)
    assert sampler.instance(7) != sampler.instance(8)


@pytest.mark.parametrize("seed", range(30))
def test_obstacle_instances_keep_every_gap_wide_enough(seed):
    import math

    scenario = _family("obstacles").instance(seed)
    circles = [(e.get("x").value, e.get("y").value, e.get("radius").value, e.get("id").name) for e in scenario.entities]
    obstacles = [c for c in circles if c[3].startswith("B")]
    assert 1 <= len(obstacles) <= 5
    for k, (x1, y1, r1, _) in enumerate(circles):
        for x2, y2, r2, _ in circles[k + 1 :]:
            assert math.hypot(x1 - x2, y1 - y2) - r1 - r2 >= 0.8


@pytest.mark.parametrize("seed", range(30))
def test_approach_instances_put_the_target_inside_the_world_at_the_drawn_range(seed):
    scenario = _family("approach").instance(seed)
    robot, target = scenario.entities
    tx, ty = target.get("x").value, target.get("y").value
    assert 0.6 <= tx <= 9.4 and 0.6 <= ty <= 9.4
    import math

    d = math.hypot(tx - robot.get("x").value, ty - robot.get("y").value)
    assert 1.0 - 1e-5 <= d <= 8.0 + 1e-5


def test_chunks_cover_every_instance_once():
    parts = chunks(103, 2)
    assert sorted(i for p in parts for i in p) == list(range(103))
    assert max(len(p) for p in parts) <= 25


def _without_wall(rows):
    return [{k: v for k, v in r.items() if k not in ("wall_s", "cpu_s")} for r in rows]


def test_parallel_sweep_gives_the_serial_results():
    spec = Spec(str(FAMILIES / "approach.pug"), seed=5)
    serial = sweep(spec, 6, workers=1)
    parallel = sweep(spec, 6, workers=2)
    assert _without_wall(serial) == _without_wall(parallel)
    assert [r["instance"] for r in serial] == list(range(6))
    assert all(r["achieved"] and r["collisions"] == 0 for r in serial)


@pytest.mark.slow
def test_the_dask_path_gives_the_local_results():
    distributed = pytest.importorskip("distributed")
    spec = Spec(str(FAMILIES / "approach.pug"), seed=11)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = sweep(spec, 6, scheduler=cluster.scheduler_address)
    assert _without_wall(remote) == _without_wall(sweep(spec, 6, workers=1))


def test_sweep_command_writes_results_and_replayable_failures(tmp_path):
    out = tmp_path / "out"
    # a cycle limit too short to reach the target: every instance fails, and is saved
    r = CliRunner().invoke(
        main,
        [
            "sweep",
            str(FAMILIES / "approach.pug"),
            "--n",
            "3",
            "--seed",
            "0",
            "--workers",
            "1",
            "--max-cycles",
            "5",
            "-o",
            str(out),
        ],
    )
    assert r.exit_code == 1, r.output
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert [row["seed"] for row in rows] == [0, 1, 2]
    with open(out / "results.csv") as fh:
        header = next(csv.reader(fh))
    for column in ("seed", "achieved", "cycles", "collisions", "fuel", "learned_skills", "wall_s", "cpu_s"):
        assert column in header
    failures = sorted((out / "failures").glob("*.pug"))
    assert [f.name for f in failures] == ["approach-0.pug", "approach-1.pug", "approach-2.pug"]
    # its replay line repeats the sweep's own cycle limit (the file keeps the family's)
    assert ";;; Replay: pug run THIS-FILE --max-cycles 5\n" in failures[0].read_text()
    # a saved failure is a standalone scenario: it checks and runs (here to the goal)
    assert CliRunner().invoke(main, ["check", str(failures[0])]).exit_code == 0
    session = make_session(failures[0])
    assert session.agent.run().achieved
    assert "achieved" in r.output and "0 / 3" in r.output


def test_a_replayed_failure_includes_a_one_file_domain_its_family_builds_on(tmp_path):
    # the family's knowledge lives in a domain file that holds a scenario of its own
    from pathlib import Path

    family = Path(__file__).parent / "domains" / "families" / "bolt.pug"
    out = tmp_path / "out"
    args = ["sweep", str(family), "--n", "1", "--seed", "0", "--workers", "1", "--max-cycles", "1", "-o", str(out)]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 1, r.output
    (failure,) = (out / "failures").glob("*.pug")
    assert "bolt.pug" in failure.read_text()
    assert CliRunner().invoke(main, ["check", str(failure)]).exit_code == 0
    assert make_session(failure).agent.run().achieved


def test_a_family_that_cannot_be_drawn_is_a_user_error(tmp_path):
    f = tmp_path / "bad.pug"
    f.write_text(
        f'(include "{bundled("kb/rover.pug")}")\n'
        "(family never :draw ((?x (uniform 0.0 1.0)))\n"
        "  :entities ((robot ^id R1 ^x ?x ^y 1.0 ^heading 0.0 ^radius 0.15 ^fuel 50.0)\n"
        "             (object ^id O1 ^type target ^x 5.0 ^y 5.0 ^radius 0.4))\n"
        "  :require ((> ?x 2.0)) :goals ((robot-at ^id (R1 O1))))\n"
    )
    r = CliRunner().invoke(main, ["sweep", str(f), "--n", "1", "--workers", "1"])
    assert r.exit_code == 2
    assert "bad.pug:2:1: error: family never: no instance satisfies :require" in r.output
    assert "Traceback" not in r.output


PICK = """\
(include "pug:kb/rover.pug")
(family pick
  :draw ((?t (choice A B)))
  :entities ((robot ^id R1 ^x 2.0 ^y 5.0 ^heading 0.0 ^radius 0.15 ^fuel 50.0)
             (object ^id A ^type target ^x 5.0 ^y 5.0 ^radius 0.4)
             (object ^id B ^type target ^x 5.0 ^y 8.0 ^radius 0.4))
  :goals ((robot-at ^id (R1 ?t)))
  :max-cycles 1000)
"""


def test_a_family_goal_may_name_a_draw(tmp_path):
    """A draw named in :goals stands for its value: each instance's goal names the
    target drawn for it (both are drawn over a few seeds), and every instance reaches it;
    a goal variable that no :draw binds is an error at its position."""
    f = tmp_path / "pick.pug"
    f.write_text(PICK, encoding="utf-8")
    kb = load([f])
    sampler = Sampler(kb.families["pick"], FunctionLibrary(kb.functions))
    drawn = {print_form(sampler.instance(seed)).split(":goals ")[1].split(")")[0] for seed in range(8)}
    assert drawn == {"((robot-at ^id (R1 A", "((robot-at ^id (R1 B"}
    r = CliRunner().invoke(main, ["sweep", str(f), "--n", "4", "--seed", "0", "--workers", "1", "-q"])
    assert r.exit_code == 0, r.output
    f.write_text(PICK.replace("(R1 ?t)", "(R1 ?u)"), encoding="utf-8")
    r = CliRunner().invoke(main, ["check", str(f)])
    assert r.exit_code == 2
    assert "pick.pug:7:29: error: unbound variable ?u in a family goal" in r.output


def test_sweep_of_a_file_without_a_family(tmp_path):
    r = CliRunner().invoke(main, ["sweep", str(bundled("scenarios/approach.pug")), "--n", "1"])
    assert r.exit_code == 2
    assert "error: this file defines no (family ...)" in r.output


def _circles(scenario):
    return [(e.get("x").value, e.get("y").value, e.get("radius").value, e.get("id").name) for e in scenario.entities]


@pytest.mark.parametrize("seed", range(30))
def test_clutter_instances_have_4_to_8_obstacles_with_gaps_the_robot_fits(seed):
    import math

    scenario = _family("clutter").instance(seed)
    circles = _circles(scenario)
    obstacles = [c for c in circles if c[3].startswith("B")]
    assert 4 <= len(obstacles) <= 8
    assert all(0.2 <= r <= 0.5 for _, _, r, _ in obstacles)
    for k, (x1, y1, r1, _) in enumerate(circles):
        for x2, y2, r2, _ in circles[k + 1 :]:
            assert math.hypot(x1 - x2, y1 - y2) - r1 - r2 >= 0.5 > 2 * 0.15


def test_clutter_start_headings_cover_every_direction():
    headings = [_family("clutter").instance(s).entities[0].get("heading").value for s in range(200)]
    assert min(headings) < -150 and max(headings) > 150


@pytest.mark.parametrize("seed", range(30))
def test_corridor_instances_wall_off_the_target_but_for_one_opening(seed):
    scenario = _family("corridor").instance(seed)
    robot, target, *posts = _circles(scenario)
    xs = {x for x, _, _, _ in posts}
    assert len(xs) == 1 and robot[0] < xs.pop() < target[0]  # one wall between robot and target
    spans = sorted((y - r, y + r) for _, y, r, _ in posts)
    assert spans[0][0] <= 0.0 + 1e-6 and spans[-1][1] >= 9.4  # from the bottom to the top
    gaps = [b[0] - a[1] for a, b in zip(spans, spans[1:], strict=False)]
    wide = [g for g in gaps if g > 0.3]  # the robot is 0.3 across
    assert len(wide) == 1 and 0.7 - 1e-5 <= wide[0] <= 1.0 + 1e-5
    assert 10.0 - spans[-1][1] < 0.3  # no way round the top either


def test_sweep_summary_reports_the_clearance_distribution_and_the_slowest_instance():
    from pug.sweep import summary

    rows = [
        {
            "achieved": True,
            "collisions": 0,
            "cycles": 10,
            "learned_skills": 1,
            "wall_s": 10 * w,
            "cpu_s": w,
            "seed": s,
            "min_clearance": g,
        }
        for s, (w, g) in enumerate([(1.0, 0.2), (3.0, 0.01), (2.0, None), (1.5, 0.07)])
    ]
    stats = summary(rows)
    assert stats["clearance"] == {"instances": 3, "min": 0.01, "p01": 0.01, "median": 0.07, "at_least_margin": 2}
    assert stats["slowest"] == 1 and stats["slowest_cpu_s"] == 3.0 and stats["median_cpu_s"] == 1.5
    assert stats["cpu_s"] == 7.5 and stats["wall_s"] == 75.0


def test_sweep_summary_counts_failures_by_cause():
    from pug.sweep import summary

    def row(achieved, reason, collisions=0):
        return {
            "achieved": achieved,
            "reason": reason,
            "collisions": collisions,
            "cycles": 5,
            "learned_skills": 1,
            "wall_s": 1.0,
            "cpu_s": 1.0,
            "seed": 0,
            "min_clearance": 0.1,
        }

    rows = [
        row(True, "goals achieved"),
        row(True, "goals achieved", collisions=2),
        row(False, "cycle limit"),
        row(False, "stuck: controls cancel — R1 ^move-rate: (a R1 T) +0.1 and (b R1 B1) -0.1 cancel since cycle 3"),
        row(False, "stuck: controls cancel — R1 ^turn-rate: (c R1 T) +1 and (d R1 B2) -1 cancel since cycle 9"),
    ]
    assert summary(rows)["causes"] == {"stuck: controls cancel": 2, "collision": 1, "cycle limit": 1}


def test_progress_goes_to_stderr_a_line_a_chunk_when_it_is_not_a_terminal(tmp_path):
    r = CliRunner().invoke(main, ["sweep", "approach", "--n", "3", "--workers", "1", "-o", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    lines = r.stderr.splitlines()
    assert [line.split(",")[0] for line in lines] == [f"sweep approach.pug: {k}/3 instances" for k in (1, 2, 3)]
    assert "3 achieved, 0 with collisions" in lines[-1]
    assert "achieved" in r.stdout and "sweep approach.pug:" not in r.stdout  # the table alone on stdout
    assert CliRunner().invoke(main, ["sweep", "approach", "--n", "2", "--workers", "1", "-q"]).stderr == ""


@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
def test_a_stopped_sweep_keeps_the_rows_finished_so_far_and_says_so_in_one_line(tmp_path, signame):
    """Ctrl-C (SIGINT to the whole process group, workers included) or SIGTERM: the
    instances that finished are in results.jsonl/.csv, in order; one line, no traceback."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "pug.cli", "sweep", "approach", "--n", "500", "--workers", "2", "-o", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a terminal's foreground job has
        # a suite started in the background (`cmd &`) ignores SIGINT, and children inherit
        # that; a terminal's foreground job does not
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    log = out / "results.jsonl"
    deadline = time.monotonic() + 120
    while not (log.exists() and log.read_text().count("\n") >= 2) and time.monotonic() < deadline:
        time.sleep(0.2)
    sig = getattr(signal, signame)
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)  # as Ctrl-C does
    else:
        proc.send_signal(sig)
    _stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig, stderr
    assert "Traceback" not in stderr
    last = stderr.strip().splitlines()[-1]
    kept = int(last.split(" after ")[1].split(" of ")[0])
    assert last == (
        f"pug: sweep stopped by {signame} after {kept} of 500 instances; their rows are in {out / 'results.csv'}"
    )
    assert 2 <= kept < 500
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["instance"] for r in rows] == sorted(r["instance"] for r in rows) and len(rows) == kept
    with open(out / "results.csv") as fh:
        assert len(list(csv.DictReader(fh))) == kept


def test_a_resumed_sweep_runs_only_what_is_missing_and_gives_the_rows_of_one_run(tmp_path):
    """`--resume`: the rows a stopped sweep left (its last line cut short, as a kill
    mid-write leaves it) are kept and only the other instances run; the result is the
    uninterrupted sweep's, in instance order. Rows of another sweep are refused."""
    whole, out = tmp_path / "whole", tmp_path / "out"
    args = ["sweep", "approach", "--n", "5", "--seed", "3", "--workers", "1"]
    assert CliRunner().invoke(main, [*args, "-o", str(whole)]).exit_code == 0
    assert CliRunner().invoke(main, ["sweep", "approach", "--n", "2", "--seed", "3", "-o", str(out)]).exit_code == 0
    stopped = (out / "results.jsonl").read_text(encoding="utf-8")
    (out / "results.jsonl").write_text(stopped + '{"instance": 2, "seed": 5, "achie', encoding="utf-8")
    before = [json.loads(line)["cpu_s"] for line in stopped.splitlines()]
    r = CliRunner().invoke(main, [*args, "-o", str(out), "--resume"])
    assert r.exit_code == 0, r.output
    # two kept, three run (chunks of one instance on one worker: a line each)
    assert [line.split(": ")[1].split(" instances")[0] for line in r.stderr.splitlines()] == ["3/5", "4/5", "5/5"]
    assert _rows_but_times(out) == _rows_but_times(whole)
    assert [json.loads(line)["cpu_s"] for line in (out / "results.jsonl").read_text().splitlines()[:2]] == before
    # another seed, or changed knowledge, is another sweep: refused, nothing overwritten
    kb = tmp_path / "extra.pug"
    kb.write_text("(concept (far ^id ?o) :elements ((object ^id ?o ^distance ?d)) :veracity (/ ?d 10.0))\n")
    for other in (["--seed", "4"], ["--kb", str(kb)]):
        r = CliRunner().invoke(main, [*args, *other, "-o", str(out), "--resume"])
        assert r.exit_code == 2, r.output
        assert r.stderr.startswith(f"{out / 'sweep.json'}:1:1: error: the rows here are from another sweep"), r.stderr
    assert _rows_but_times(out) == _rows_but_times(whole)
    # fewer instances than the folder holds would drop rows: refused
    r = CliRunner().invoke(main, ["sweep", "approach", "--n", "4", "--seed", "3", "-o", str(out), "--resume"])
    assert r.exit_code == 2 and "holds instances up to 4: resume with --n 5 or more" in r.output
    assert _rows_but_times(out) == _rows_but_times(whole)
    r = CliRunner().invoke(main, [*args, "--resume"])
    assert r.exit_code == 2 and "--resume needs -o DIR" in r.output


def test_a_folder_named_like_a_bundled_family_does_not_hide_it(tmp_path, monkeypatch):
    """`pug sweep approach -o approach`, then the same with --resume from where the
    results folder now is: the family is still the bundled one."""
    monkeypatch.chdir(tmp_path)
    args = ["sweep", "approach", "--n", "2", "--workers", "1", "-q", "-o", "approach"]
    assert CliRunner().invoke(main, args).exit_code == 0
    r = CliRunner().invoke(main, [*args, "--resume"])
    assert r.exit_code == 0, r.output


def _rows_but_times(folder) -> list[dict]:
    rows = [json.loads(line) for line in (folder / "results.jsonl").read_text(encoding="utf-8").splitlines()]
    return [{k: v for k, v in r.items() if k not in ("wall_s", "cpu_s")} for r in rows]


@pytest.mark.parametrize(("family", "seed"), [("clutter", 1), ("obstacles", 0)])  # clutter 0 costs 12 CPU s
def test_the_same_sweep_twice_gives_identical_rows(family, seed, tmp_path):
    """Issue 13: the same command twice gives identical rows, all but the times. Each
    run is a fresh process with its own hash seed (so any order taken from a set of
    strings would differ) on two workers (so which worker runs which instance, after
    which others, is up to timing: three instances, so one worker runs two)."""
    runs = []
    for hash_seed in ("1", "2"):
        out = tmp_path / f"run-{hash_seed}"
        cmd = [sys.executable, "-m", "pug.cli", "sweep", family, "--n", "3", "--seed", str(seed), "--workers", "2"]
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        done = subprocess.run([*cmd, "-o", str(out)], env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode in (0, 1), done.stderr
        runs.append(_rows_but_times(out))
    assert [r["seed"] for r in runs[0]] == [seed, seed + 1, seed + 2]
    assert runs[0] == runs[1]


def test_the_outcome_plot_draws_every_family_it_is_given(tmp_path):
    """scripts/plot_sweep.py (docs/sweeps.md's figures): one row per results folder,
    a family without obstacles (no clearance) and one with a failure that touched."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("plot_sweep", Path(__file__).parents[1] / "scripts" / "plot_sweep.py")
    plot = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(plot)
    ok = {
        "achieved": True,
        "reason": "goals achieved",
        "cycles": 300,
        "collisions": 0,
        "min_clearance": 0.1,
        "cpu_s": 1.0,
        "learned_skills": 2,
    }
    touched = {
        **ok,
        "achieved": False,
        "reason": "stuck: the world does not change",
        "collisions": 1,
        "min_clearance": 0.0,
    }
    rows = {"clutter": [ok, {**ok, "min_clearance": 0.03}, touched], "approach": [{**ok, "min_clearance": None}]}
    for name, family in rows.items():
        (tmp_path / name).mkdir()
        lines = [json.dumps({"instance": k, "seed": k, "wall_s": 1.0, **r}) for k, r in enumerate(family)]
        (tmp_path / name / "results.jsonl").write_text("\n".join(lines) + "\n", encoding="utf-8")
    out = tmp_path / "out.png"
    assert plot.main([str(out), str(tmp_path / "clutter"), str(tmp_path / "approach")]) == 0
    assert out.read_bytes().startswith(b"\x89PNG")
    assert plot.main([str(out), str(tmp_path / "nowhere")]) == 2
