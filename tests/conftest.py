"""Shared fixtures: the bundled knowledge, small knowledge bases from text, percepts,
and the `pug` command run in-process."""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest
from click.testing import CliRunner

from pug.cli import main
from pug.session import bundled
from pug.syntax import ast
from pug.syntax.builder import Builder
from pug.syntax.loader import load
from pug.syntax.reader import read

KB = bundled("kb")
SCENARIOS = bundled("scenarios")
ROVER = KB / "rover.pug"
ROVER_SKILLS = KB / "rover-skills.pug"


def kb_from(*paths):
    return load([str(p) for p in paths])


@pytest.fixture(scope="session")
def rover_kb():
    """rover.pug with the hand-written Table 2 skills (rover-skills.pug)."""
    return kb_from(ROVER_SKILLS)


@pytest.fixture
def write(tmp_path):
    """write(name, text) -> path of a file holding the dedented text."""

    def _write(name: str, text: str) -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(text), encoding="utf-8")
        return path

    return _write


@pytest.fixture
def kb_text(write):
    """kb_text(text) -> a KnowledgeBase loaded from the text (includes relative to tmp)."""
    counter = iter(range(10_000))

    def _kb(text: str):
        return kb_from(write(f"kb{next(counter)}.pug", text))

    return _kb


def expr(text: str, file: str = "<test>") -> ast.Expr:
    """One expression parsed from text."""
    items, _ = read(text, file)
    builder = Builder(file, text)
    e = builder.expr(items[0])
    assert e is not None and not builder.errors, builder.errors
    return e


def rover_percepts(objects, *, move=0.0, turn=0.0, radius=0.15, fuel=50.0):
    """Egocentric percepts: objects as (id, type, distance, angle, radius)."""
    out = {"robot": [{"id": "R1", "radius": radius, "fuel": fuel, "move-rate": move, "turn-rate": turn}]}
    rows = out.setdefault("object", [])
    for ident, kind, d, a, r in objects:
        rows.append({"id": ident, "type": kind, "distance": d, "angle": a, "radius": r})
    return out


@dataclass
class Ran:
    code: int
    stdout: str
    stderr: str


@pytest.fixture
def pug_cli():
    """pug_cli(*args) -> Ran(code, stdout, stderr), the command run in-process."""

    def _run(*args) -> Ran:
        result = CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)
        return Ran(result.exit_code, result.stdout, result.stderr)

    return _run
