"""The command line's small promises (CONTRACT §2): `pug list`, bundled scenarios by
name, --scenario for a file holding several, `learn --no-learn` refused, exit statuses
in every --help, check/fmt/learn -o saying what they did, `fmt --check` showing the
diff, one plain line for errors outside .pug text, and `run` rejecting what `check`
rejects before anything runs."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import SCENARIOS

from pug.cli import main


def test_list_names_every_bundled_file_with_its_kind_and_what_it_is(pug_cli):
    """A line a file: name (what run/--kb/sweep take), kind, then a description or, with
    --paths, the include name and the path; nothing else, so `cut -d' ' -f1` gives names."""
    ran = pug_cli("list")
    paths = pug_cli("list", "--paths")
    assert ran.code == 0 and paths.code == 0
    rows = [line.split(None, 2) for line in ran.stdout.splitlines()]
    where = {(r[0], r[1]): r[2:] for r in (line.split() for line in paths.stdout.splitlines())}
    expected = set()
    for folder, kind in (("kb", "kb"), ("scenarios", "scenario"), ("scenarios/families", "family")):
        for path in (SCENARIOS.parent / folder).glob("*.pug"):
            expected.add((path.stem, kind))
            assert where[(path.stem, kind)] == [f"pug:{folder}/{path.name}", str(path)]
    assert {(r[0], r[1]) for r in rows} == expected and len(rows) == len(expected)
    assert all(len(r) == 3 and r[2] for r in rows)  # every bundled file says what it is
    assert ["approach", "scenario", "§5.2: the robot faces the target O1 at distance 3.0 and angle 0."] in rows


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


TANK = """\
;;; a tank drained toward low, whose veracity divides by the level (0 one full step on)
(control tank ^drain :max 2.0)
(concept (low ^id ?t)
  :elements ((tank ^id ?t ^level ?l))
  :veracity (min 1.0 (/ 0.5 ?l)))
(process (draining ?t)
  :elements ((tank ^id ?t ^drain ?u))
  :changes ((tank ^id ?t ^level (- 0.0 ?u))))
(scenario drain :world process
  :entities ((tank ^id T1 ^level 2.0 ^drain 0.0))
  :goals ((low ^id T1)))
"""


def test_a_fault_inside_a_learned_function_points_at_text_the_user_can_read(pug_cli, tmp_path, monkeypatch):
    """With -o, what was learned is written and the error points into that file; to
    stdout, the learned form is shown whole; reloaded, the file's own line is shown."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tank.pug").write_text(TANK, encoding="utf-8")
    ran = pug_cli("learn", "tank.pug", "-o", "l.pug", "-q")
    assert ran.code == 2 and "Traceback" not in ran.stderr
    first, source, caret = ran.stderr.splitlines()[:3]
    match = re.match(
        r"l\.pug:(\d+):(\d+): error: division by zero \(with \?l=0\), in the learned function \*low", first
    )
    assert match, ran.stderr
    line, col = int(match[1]), int(match[2])
    written = (tmp_path / "l.pug").read_text(encoding="utf-8").splitlines()
    assert source == "  " + written[line - 1] and written[line - 1][col - 1 :].startswith("(/ 0.5 ?l)")
    assert caret == "  " + " " * (col - 1) + "^"

    ran = pug_cli("learn", "tank.pug", "-q")
    assert ran.code == 2 and ran.stdout == ""
    lines = ran.stderr.splitlines()
    assert lines[0].startswith("learned function *low:2:3: error: division by zero")
    assert lines[1] == "    (/ 0.5 ?l))" and lines[3:] == [
        "  the learned function *low, learned in this run:",
        "    (function *low (?l)",
        "      (/ 0.5 ?l))",
    ]

    ran = pug_cli("run", "tank.pug", "--kb", "l.pug", "--no-learn", "-q")
    assert ran.code == 2 and ran.stderr.startswith(f"l.pug:{line}:{col}: error: division by zero")


def test_the_python_api_raises_the_same_readable_fault(tmp_path):
    import pug

    (tmp_path / "tank.pug").write_text(TANK, encoding="utf-8")
    agent = pug.Agent(pug.load(tmp_path / "tank.pug"), learn=True)
    with pytest.raises(pug.PugError) as info:
        agent.run()
    shown = info.value.render().splitlines()
    assert shown[0].startswith("learned function *low:2:3: error: division by zero")
    assert shown[1] == "    (/ 0.5 ?l))" and "  the learned function *low, learned in this run:" in shown


DOMAINS = Path(__file__).parent / "domains"


def _commented(text: str) -> str:
    """A user's copy of a domain: a comment above every form and at the end of a line."""
    lines = [";;; my heat pump, my notes", ""]
    for line in text.splitlines():
        if line.startswith("("):
            lines.append(f";; before {line.split()[0]} {line.split()[1]}")
        lines.append(line + ("  ; mine" if line.startswith("(control") else ""))
    return "\n".join([*lines, "; the end"]) + "\n"


def test_a_domain_learned_onto_itself_keeps_every_comment_where_it_was(pug_cli, tmp_path):
    """`pug learn D.pug -o D.pug --force` keeps the user's text whole (comments, layout)
    ahead of what was learned; the file checks, reruns without learning, and learning
    onto it again (nothing new to learn) leaves it byte-identical."""
    mine = tmp_path / "heat.pug"
    mine.write_text(_commented((DOMAINS / "thermostat-heat.pug").read_text(encoding="utf-8")), encoding="utf-8")
    before = mine.read_text(encoding="utf-8")
    ran = pug_cli("learn", mine, "-o", mine, "--force", "-q")
    assert ran.code == 0, ran.stderr
    after = mine.read_text(encoding="utf-8")
    assert after.startswith(before), "the user's text did not survive as it was"
    assert "(skill (power-plus-to-comfortable" in after[len(before) :]
    assert "(include " not in after, "a file learned onto itself must not include itself"
    assert pug_cli("check", mine).code == 0
    assert pug_cli("run", mine, "--no-learn", "-q").code == 0
    again = pug_cli("learn", mine, "-o", mine, "--force", "-q")
    assert again.code == 0, again.stderr
    assert mine.read_text(encoding="utf-8") == after


def test_a_scenario_file_learned_onto_itself_keeps_its_scenario(pug_cli, tmp_path):
    """A scenario file that includes its domain, learned onto itself: the scenario and
    the include stay, learned forms follow, and no include is written twice."""
    mine = tmp_path / "cold.pug"
    text = (
        f'; my own start\n(include "{DOMAINS / "thermostat-heat.pug"}")\n'
        "(scenario cold :world process\n"
        "  :entities ((room ^id K1 ^temperature 12.0 ^outside 8.0) (heat-pump ^id H1 ^room K1))\n"
        "  :goals ((comfortable ^id K1)) :threshold 0.9 :max-cycles 200)\n"
    )
    mine.write_text(text, encoding="utf-8")
    ran = pug_cli("learn", mine, "--scenario", "cold", "-o", mine, "--force", "-q")
    assert ran.code == 0, ran.stderr
    after = mine.read_text(encoding="utf-8")
    assert after.startswith(text) and after.count("(include ") == 1 and "(skill " in after
    assert pug_cli("run", mine, "--scenario", "cold", "--no-learn", "-q").code == 0
