"""Shared fixtures: the bundled knowledge, small knowledge bases from text, percepts,
and the `pug` command run in-process; the suite's Hypothesis profiles, its
`--family-starts` option, and how it runs in parallel (`pytest -n auto`)."""

from __future__ import annotations

import os
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import settings

from pug.cli import main
from pug.session import bundled
from pug.syntax import ast
from pug.syntax.builder import Builder
from pug.syntax.loader import load
from pug.syntax.reader import read

# Hypothesis draws some values from the constants in the source of "local" modules, those
# outside site-packages: with pug installed editable that is all of pug (and which of its
# modules earlier tests happened to import), with a plain install (CI's, .ci/run) none of
# it. The same seed then gave different examples in the two, and a property could fail in
# one and pass in the other on identical code. The pool is emptied, as a plain install
# has it, so an example depends on the seed alone (Hypothesis offers no setting for it).
try:
    from hypothesis.internal.conjecture import providers as _providers
    from hypothesis.internal.constants_ast import Constants as _Constants
except ImportError:  # a Hypothesis older than its local constants: nothing to empty
    pass
else:
    _NO_CONSTANTS = _Constants()
    _providers._get_local_constants = lambda: _NO_CONSTANTS

# "stable" (the default): the same examples on every run, in CI and at a desk alike, so
# a failure is one anyone can reproduce. "explore" (HYPOTHESIS_PROFILE=explore): fresh
# random examples on each run, and failures kept in .hypothesis/ to replay first next time.
settings.register_profile("stable", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "stable"))

FAMILY_STARTS = 10  # random starts per family in the slow suite (--family-starts; 40 or 200 on demand)


def pytest_addoption(parser):
    parser.addoption(
        "--family-starts",
        type=int,
        default=FAMILY_STARTS,
        help=f"random starts per family in tests/test_domains.py's slow sweep (default {FAMILY_STARTS}; 200 on demand)",
    )


# Tests marked xdist_group share state that must stay in one process: a document's
# examples run in order in one scratch folder (test_docs), a domain is learned once for
# the tests that read what it learned (test_domains). `-n N` alone load-balances test by
# test, so it is read as --dist loadgroup (the same as load for unmarked tests). A worker
# parses the command line again, so it is told through its workerinput.


@pytest.hookimpl(tryfirst=True)
def pytest_configure(config):
    if getattr(config.option, "dist", "no") == "load":
        config.option.dist = "loadgroup"
    if getattr(config, "workerinput", {}).get("loadgroup"):
        config.option.loadgroup = True  # read by the worker when it sends its collection


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node):
    node.workerinput["loadgroup"] = node.config.option.dist == "loadgroup"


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
