"""The command line's small promises (CONTRACT §2): `pug list`, bundled scenarios by
name, --scenario for a file holding several, `learn --no-learn` refused, exit statuses
in every --help, check/fmt/learn -o saying what they did, `fmt --check` showing the
diff, one plain line for errors outside .pug text, and `run` rejecting what `check`
rejects before anything runs."""

from __future__ import annotations

import re

import pytest
from conftest import SCENARIOS

from pug.cli import main


def test_list_names_every_bundled_file(pug_cli):
    ran = pug_cli("list")
    assert ran.code == 0
    for folder, pattern in (("kb", "*.pug"), ("scenarios", "*.pug"), ("scenarios/families", "*.pug")):
        root = SCENARIOS.parent / folder
        for path in root.glob(pattern):
            assert re.search(rf"^  {re.escape(path.stem)}\s", ran.stdout, re.M), path
    assert "scenarios (scenarios/):" in ran.stdout and "families (scenarios/families/):" in ran.stdout


def test_a_bundled_scenario_runs_by_name(pug_cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing called "approach" here
    ran = pug_cli("run", "approach", "--kb", SCENARIOS.parent / "kb" / "rover-skills.pug", "--no-learn", "-q")
    assert ran.code == 0, ran.stderr


def test_an_unknown_name_is_one_plain_line_with_a_suggestion(pug_cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ran = pug_cli("run", "aproach")
    assert ran.code == 2
    assert ran.stderr.strip().splitlines() == [ran.stderr.strip()]  # one line
    assert ran.stderr.startswith("pug: error: 'aproach' is neither a file nor a bundled scenario")
    assert "(did you mean 'approach'?)" in ran.stderr


TWO = """\
(include "{kb}")
(scenario near
  :entities ((robot ^id R1 ^x 2.0 ^y 5.0) (object ^id O1 ^type target ^x 5.0 ^y 5.0))
  :goals ((robot-at ^id (R1 O1)))
  :max-cycles 3)
(scenario far
  :entities ((robot ^id R1 ^x 1.0 ^y 5.0) (object ^id O1 ^type target ^x 9.0 ^y 5.0))
  :goals ((robot-at ^id (R1 O1)))
  :max-cycles 3)
"""


def test_a_file_with_several_scenarios_needs_scenario(pug_cli, tmp_path):
    path = tmp_path / "two.pug"
    path.write_text(TWO.format(kb=SCENARIOS.parent / "kb" / "rover.pug"), encoding="utf-8")
    ran = pug_cli("run", path, "--no-learn", "-q")
    assert ran.code == 2
    assert "holds 2 scenarios (near, far): choose one with --scenario NAME" in ran.stderr
    trace = tmp_path / "t.jsonl"
    ran = pug_cli("run", path, "--scenario", "far", "--no-learn", "-q", "--trace", trace)
    assert ran.code == 1  # three cycles are not enough; what matters is which scenario ran
    assert '"scenario": "far"' in trace.read_text(encoding="utf-8").splitlines()[0]
    ran = pug_cli("run", path, "--scenario", "fra", "--no-learn", "-q")
    assert ran.code == 2 and "no scenario 'fra' in this file; it holds near, far (did you mean 'far'?)" in ran.stderr


def test_learn_refuses_no_learn(pug_cli):
    ran = pug_cli("learn", "approach", "--no-learn")
    assert ran.code == 2
    assert "pug learn always learns" in ran.stderr


@pytest.mark.parametrize("command", ["run", "learn", "check", "fmt", "sweep", "list", "explain", "view"])
def test_every_help_gives_the_exit_statuses(pug_cli, command):
    ran = pug_cli(command, "--help")
    assert ran.code == 0
    assert "Exit status: 0" in ran.stdout


def test_check_says_what_it_did(pug_cli):
    ran = pug_cli("check", SCENARIOS / "approach.pug", SCENARIOS / "cart.pug")
    assert ran.code == 0
    assert ran.stdout.strip() == "checked 2 files: no errors"


def test_warnings_keep_exit_status_zero(pug_cli, tmp_path):
    path = tmp_path / "w.pug"
    path.write_text(
        "(control tank ^inflow :max 1.0)\n"
        "(concept (full ^id ?t) :elements ((tank ^id ?t ^level ?l)) :veracity (/ ?l 10.0))\n"
        "(process (fill ?t) :elements ((tank ^id ?t ^inflow ?u)) :changes ((tank ^id ?t ^levl ?u)))\n"
        "(scenario s :world process :entities ((tank ^id T1 ^level 0.0)) :goals ((full ^id T1)))\n",
        encoding="utf-8",
    )
    ran = pug_cli("check", path)
    assert ran.code == 0
    assert f"{path}:3:80: warning: process 'fill' changes ^levl of a tank" in ran.stderr
    assert "(did you mean ^level?)" in ran.stderr
    assert ran.stdout.strip() == "checked 1 file: no errors, 1 warning"


def test_fmt_says_what_it_did_and_check_shows_the_diff(pug_cli, tmp_path):
    path = tmp_path / "f.pug"
    path.write_text("(control robot ^move-rate   :max 0.1)\n", encoding="utf-8")
    ran = pug_cli("fmt", "--check", path)
    assert ran.code == 1
    assert f"--- {path}" in ran.stdout and "-(control robot ^move-rate   :max 0.1)" in ran.stdout
    assert "+(control robot ^move-rate :max 0.1)" in ran.stdout
    assert f"would reformat {path}" in ran.stderr
    assert path.read_text(encoding="utf-8") == "(control robot ^move-rate   :max 0.1)\n"
    ran = pug_cli("fmt", path)
    assert ran.code == 0 and ran.stdout.strip() == f"reformatted {path}"
    ran = pug_cli("fmt", path)
    assert ran.code == 0 and ran.stdout.strip() == "1 file already formatted"


def test_errors_outside_pug_text_are_one_plain_line(pug_cli, tmp_path):
    for args, message in (
        (("--plot", tmp_path / "a.jpg"), "pug: error: cannot plot to"),
        (("--trace", tmp_path / "no" / "t.jsonl"), "pug: error: cannot write trace"),
    ):
        ran = pug_cli("run", "approach", "--no-learn", "-q", *args)
        assert ran.code == 2
        assert ran.stderr.startswith(message) and len(ran.stderr.strip().splitlines()) == 1, ran.stderr
    for command, args, message in (("learn", ("-o", tmp_path / "no" / "l.pug"), "pug: error: cannot write"),):
        ran = pug_cli(command, "approach", "-q", *args)
        assert ran.code == 2
        assert ran.stderr.startswith(message) and len(ran.stderr.strip().splitlines()) == 1, ran.stderr


def test_run_rejects_what_check_rejects_before_running(pug_cli, tmp_path):
    """A misspelt attribute once ran with the heading silently 0."""
    path = tmp_path / "h.pug"
    path.write_text(
        f'(include "{SCENARIOS.parent / "kb" / "rover.pug"}")\n'
        "(scenario s :entities ((robot ^id R1 ^x 2.0 ^y 5.0 ^heding 90.0)\n"
        "                       (object ^id O1 ^type target ^x 5.0 ^y 5.0))\n"
        "  :goals ((robot-at ^id (R1 O1))))\n",
        encoding="utf-8",
    )
    for command in ("check", "run"):
        ran = pug_cli(command, path, *(["-q"] if command == "run" else []))
        assert ran.code == 2
        assert (
            f"{path}:2:52: error: unknown attribute ^heding of a robot in rover2d (did you mean ^heading?)"
            in ran.stderr
        )


def test_main_is_the_click_group():
    assert "list" in main.commands


def test_a_sweep_output_that_cannot_be_a_folder_fails_before_any_instance_runs(pug_cli, tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("not a folder\n")
    ran = pug_cli("sweep", "approach", "--n", "1", "--workers", "1", "-q", "-o", afile / "x")
    assert ran.code == 2
    assert ran.stderr.startswith(f"pug: error: cannot write results to {afile / 'x'}"), ran.stderr
    assert len(ran.stderr.strip().splitlines()) == 1, ran.stderr


def test_learn_quiet_prints_nothing(pug_cli, tmp_path):
    ran = pug_cli("learn", "approach", "-q", "-o", tmp_path / "l.pug")
    assert ran.code == 0 and ran.stdout == "" and (tmp_path / "l.pug").exists()


def test_a_goal_just_short_of_the_threshold_does_not_print_as_reaching_it():
    from pug.report import _beside

    assert _beside(0.79996, 0.8) == "0.79996"
    assert _beside(0.8, 0.8) == "0.800" and _beside(0.8704, 0.9) == "0.870"


def test_check_and_kb_take_bundled_names(pug_cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing here: the names must come from the bundle
    ran = pug_cli("check", "approach", "rover-skills")
    assert ran.code == 0 and "checked 2 files: no errors" in ran.stdout, ran.stderr
    ran = pug_cli("run", "approach", "--kb", "rover-skills", "--no-learn", "-q")
    assert ran.code == 0, ran.stderr
    ran = pug_cli("check", "rover-skils")
    assert ran.code == 2 and "bundled knowledge file" in ran.stderr and "rover-skills" in ran.stderr, ran.stderr
