"""Docs that cannot go stale: every shell example in README.md and docs/*.md runs, and
the output an example shows is the output it gives.

How examples are written (docs/language.md, "Examples in the docs", says the same):

- A ```sh block holds commands, one a line (a trailing ``# comment`` is dropped). Each
  must exit 0 (``<!-- docs-test: status 0 1 -->`` allows others: a sweep exits 1 when
  an instance fails).
- A ```console block holds ``$ command`` lines, each followed by the output it shows
  (stdout and stderr together); a line ``...`` stands for any number of lines.
- HTML comments on the lines just before a block say how it is tested:
  ``<!-- docs-test: fast -->`` runs it in the fast suite (otherwise it is `slow`: whole
  runs that learn, sweeps); ``<!-- docs-test: skip REASON -->`` never runs it (installs,
  placeholders such as FAMILY.pug, a cluster); ``<!-- docs-test: needs MODULE -->`` runs
  it only where MODULE imports (an optional extra); ``<!-- docs-test: small OLD => NEW;
  ... -->`` runs it with OLD replaced by NEW (an N = 1000 sweep runs with N = 4).

Each document's examples run in order in one scratch copy of the repository's
grammars/, kb/, scenarios/, docs/, scripts/ and tests/corpus/, from its root, as a reader would type
them there; nothing is written into the checkout.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
COPIED = ("grammars", "kb", "scenarios", "docs", "scripts", "tests/corpus")
FENCE = re.compile(r"^```(sh|console)[ \t]*\n(.*?)^```", re.S | re.M)
DIRECTIVE = re.compile(r"<!--\s*docs-test:\s*(\w+)\s*(.*?)\s*-->")


@dataclass
class Example:
    doc: Path
    line: int  # of the opening fence
    kind: str  # "sh" or "console"
    body: str
    directives: dict[str, str] = field(default_factory=dict)

    @property
    def id(self) -> str:
        return f"{self.doc.relative_to(ROOT)}:{self.line}"


def examples(doc: Path) -> list[Example]:
    text = doc.read_text(encoding="utf-8")
    out = []
    for m in FENCE.finditer(text):
        line = text.count("\n", 0, m.start()) + 1
        before = text[: m.start()].rstrip("\n").split("\n")
        directives: dict[str, str] = {}
        while before and DIRECTIVE.fullmatch(before[-1].strip()):
            d = DIRECTIVE.fullmatch(before.pop().strip())
            directives[d[1]] = d[2]
        out.append(Example(doc, line, m[1], m[2], directives))
    return out


ALL = [e for doc in DOCS for e in examples(doc)]


def _marks(e: Example) -> list:
    marks = []
    if "skip" in e.directives:
        marks.append(pytest.mark.skip(reason=e.directives["skip"] or "marked skip in the docs"))
    if "fast" not in e.directives:
        marks.append(pytest.mark.slow)
    marks.append(pytest.mark.xdist_group(e.id.split(":")[0]))  # one scratch folder, in order, under xdist
    return marks


def commands(e: Example) -> list[tuple[str, list[str] | None]]:
    """(command, expected output lines or None) for each command of the example."""
    small = [tuple(part.split("=>", 1)) for part in e.directives.get("small", "").split(";") if "=>" in part]

    def shrink(cmd: str) -> str:
        for old, new in small:
            cmd = cmd.replace(old.strip(), new.strip())
        return cmd

    if e.kind == "sh":
        out = []
        for raw in e.body.splitlines():
            cmd = re.sub(r"\s+#.*$", "", raw).strip()
            if cmd and not cmd.startswith("#"):
                out.append((shrink(cmd), None))
        return out
    out: list[tuple[str, list[str] | None]] = []
    for raw in e.body.splitlines():
        if raw.startswith("$ "):
            out.append((shrink(raw[2:].strip()), []))
        elif out:
            out[-1][1].append(raw.rstrip())
    return out


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    """One scratch repository root per document, shared by its examples in order."""
    roots: dict[Path, Path] = {}

    def root_for(doc: Path) -> Path:
        if doc not in roots:
            root = tmp_path_factory.mktemp(doc.stem)
            for name in COPIED:
                shutil.copytree(ROOT / name, root / name)
            roots[doc] = root
        return roots[doc]

    return root_for


def run(cmd: str, cwd: Path) -> subprocess.CompletedProcess:
    argv = shlex.split(cmd)
    if argv[0] == "pug":  # the pug of this checkout, whatever is on PATH
        argv = [sys.executable, "-m", "pug.cli", *argv[1:]]
    elif argv[0] == "python":
        argv[0] = sys.executable
    env = {**os.environ, "COLUMNS": "100", "NO_COLOR": "1", "TERM": "dumb"}
    return subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=900, env=env)


def matches(expected: list[str], got: list[str]) -> bool:
    """Lines equal, `...` standing for any number of lines."""
    if not expected:
        return not got
    if expected[0] == "...":
        return any(matches(expected[1:], got[i:]) for i in range(len(got) + 1))
    return bool(got) and expected[0] == got[0] and matches(expected[1:], got[1:])


@pytest.mark.parametrize("example", [pytest.param(e, id=e.id, marks=_marks(e)) for e in ALL])
def test_example(example: Example, scratch):
    needs = example.directives.get("needs")
    if needs and importlib.util.find_spec(needs) is None:
        pytest.skip(f"needs {needs}")
    root = scratch(example.doc)
    for cmd, expected in commands(example):
        done = run(cmd, root)
        shown = f"{example.id}: $ {cmd}\n--- stdout\n{done.stdout}\n--- stderr\n{done.stderr}"
        if expected is None:
            allowed = {int(c) for c in example.directives.get("status", "0").split()}
            assert done.returncode in allowed, shown
        else:
            got = [line.rstrip() for line in (done.stdout + done.stderr).splitlines()]
            while expected and not expected[-1]:
                expected = expected[:-1]
            assert matches(expected, got), shown


def test_every_document_with_commands_has_examples_found():
    """The fence pattern finds the blocks (a typo in it would make this file test nothing)."""
    assert len(ALL) >= 10
    assert any(e.kind == "console" and "fast" in e.directives for e in ALL)


# documents still being rid of machine paths (none now)
IN_PROGRESS: dict[str, str] = {}


@pytest.mark.parametrize(
    "doc",
    [
        pytest.param(d, id=str(d.relative_to(ROOT)), marks=[pytest.mark.xfail(reason=IN_PROGRESS[d.name])])
        if d.name in IN_PROGRESS
        else pytest.param(d, id=str(d.relative_to(ROOT)))
        for d in [*DOCS, *sorted((ROOT / "docs").rglob("*.pug"))]
    ],
)
def test_no_machine_paths_in_the_docs(doc):
    """No absolute paths of the machine the docs were written on."""
    home = re.compile(r"(/home/|/Users/|/work/|/tmp/pytest|C:\\Users)")
    for n, line in enumerate(doc.read_text(encoding="utf-8").splitlines(), 1):
        assert not home.search(line), f"{doc.relative_to(ROOT)}:{n}: {line}"
