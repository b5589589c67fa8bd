"""The corpus of malformed and invalid inputs (tests/corpus/): `pug check` on each file
exits 2 and reports exactly the errors the file's header announces, each as
FILE:LINE:COL: error: MESSAGE with the source line and a caret, and never a traceback.

Each corpus file starts with one or more lines ``; expect: [FILE:]LINE:COL PHRASE``:
an error at that position whose message contains PHRASE (``; warning: ...`` the same
for a warning; a file with warnings only must exit 0) (FILE defaults to the corpus
file itself; positions count the header lines). Files that cannot hold a comment are
listed in EXPECT instead. Files under tests/corpus/lib/ are helpers that corpus files
include, not cases of their own.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from pug.cli import main

CORPUS = Path(__file__).parent / "corpus"
CASES = sorted(p.name for p in CORPUS.glob("*.pug"))
EXPECT = {"empty.pug": [("error", "empty.pug", 1, 1, "file holds no forms")]}
HEADER = re.compile(
    r"^; (?P<kind>expect|warning): (?:(?P<file>[^\s:]+):)?(?P<line>\d+):(?P<col>\d+) (?P<phrase>.+?)\r?$"
)
ERROR_LINE = re.compile(r"^(?P<file>[^\s].*?):(?P<line>\d+):(?P<col>\d+): error: (?P<message>.*)$")
REPORT_LINE = re.compile(r"^(?P<file>[^\s].*?):(?P<line>\d+):(?P<col>\d+): (?P<kind>error|warning): (?P<message>.*)$")


def expectations(name: str) -> list[tuple[str, str, int, int, str]]:
    """(kind, file, line, column, phrase) announced by the file's header."""
    if name in EXPECT:
        return EXPECT[name]
    out = []
    lines = (CORPUS / name).read_bytes().split(b"\n")
    if lines and lines[0].startswith(b"; ") and not HEADER.match(lines[0].decode("utf-8", errors="replace")):
        lines = lines[1:]  # a first line saying what the mistake is
    for raw in lines:
        m = HEADER.match(raw.decode("utf-8", errors="replace"))
        if not m:
            break
        kind = "error" if m["kind"] == "expect" else "warning"
        out.append((kind, m["file"] or name, int(m["line"]), int(m["col"]), m["phrase"]))
    return out


def run_check(monkeypatch, *files: str) -> tuple[int, str]:
    monkeypatch.chdir(CORPUS)  # positions are reported with the paths as given
    result = CliRunner().invoke(main, ["check", *files])
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    return result.exit_code, result.stdout + result.stderr


def test_corpus_is_big_enough():
    assert len(CASES) >= 30


@pytest.mark.parametrize("name", CASES)
def test_corpus_case(name, monkeypatch):
    expected = expectations(name)
    assert expected, f"{name} has no '; expect:' header"
    code, output = run_check(monkeypatch, name)
    errors = sum(1 for e in expected if e[0] == "error")
    assert code == (2 if errors else 0), output
    assert "Traceback" not in output
    reports = [m for m in map(REPORT_LINE.match, output.splitlines()) if m]
    found = [(m["kind"], m["file"], int(m["line"]), int(m["col"]), m["message"]) for m in reports]
    for kind, file, line, col, phrase in expected:
        assert any((k, f, ln, c) == (kind, file, line, col) and phrase in msg for k, f, ln, c, msg in found), (
            f"expected {file}:{line}:{col}: {kind}: ... {phrase!r} in:\n{output}"
        )
    assert len(found) == len(expected), f"unexpected extra reports:\n{output}"
    if errors:
        assert output.rstrip().splitlines()[-1].startswith(f"{errors} error{'s' if errors != 1 else ''}")


def test_the_corpus_holds_at_least_15_scenario_mistakes():
    """Misspelt attributes and types, missing attributes, impossible values, goals that
    can never hold: each caught by `pug check` before anything runs."""
    scenario_cases = [n for n in CASES if "(scenario" in (CORPUS / n).read_text(encoding="utf-8", errors="replace")]
    caught = [n for n in scenario_cases if any(k == "error" for k, *_ in expectations(n))]
    assert len(caught) >= 15, caught


@pytest.mark.parametrize("name", ["three-errors.pug", "unbound-variable.pug", "unknown-world.pug"])
def test_errors_show_source_line_and_caret(name, monkeypatch):
    _code, output = run_check(monkeypatch, name)
    lines = output.splitlines()
    text = (CORPUS / name).read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines):
        m = ERROR_LINE.match(line)
        if not m:
            continue
        source, caret = lines[i + 1], lines[i + 2]
        assert source == "  " + text[int(m["line"]) - 1]
        assert caret == "  " + " " * (int(m["col"]) - 1) + "^"


def test_one_file_reports_three_different_errors(monkeypatch):
    code, output = run_check(monkeypatch, "three-errors.pug")
    assert code == 2
    messages = [m["message"] for m in map(ERROR_LINE.match, output.splitlines()) if m]
    assert len(messages) == 3
    assert any("unbound variable ?dd" in m for m in messages)
    assert any("undefined predicate 'robot-nearr'" in m for m in messages)
    assert any("^move-rat" in m and "not declared" in m for m in messages)
    assert output.rstrip().endswith("3 errors")


def test_shared_include_errors_are_reported_once(monkeypatch, tmp_path):
    """Each file is checked on its own, but an error in a file both include is one error."""
    lib = tmp_path / "lib.pug"
    lib.write_text("(concept (c ^id ?r)\n  :elements ((robot ^id ?r))\n  :veracity ?x)\n", encoding="utf-8")
    for name in ("a.pug", "b.pug"):
        (tmp_path / name).write_text('(include "lib.pug")\n', encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(main, ["check", "a.pug", "b.pug"])
    assert result.exit_code == 2
    assert result.stderr.count("lib.pug:3:13: error: unbound variable ?x") == 1
    assert result.stderr.rstrip().endswith("1 error")


def test_the_real_command_on_the_whole_corpus():
    """One real process over every case: exit 2, positioned errors, no traceback."""
    proc = subprocess.run(
        [sys.executable, "-m", "pug.cli", "check", "--each", *CASES],
        cwd=CORPUS,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr + proc.stdout
    reported = {m["file"] for m in map(REPORT_LINE.match, proc.stderr.splitlines()) if m}
    assert set(CASES) - reported <= {"include-cycle-a.pug", "include-cycle-b.pug", "error-in-include.pug"}
    assert "unknown location" not in proc.stderr
