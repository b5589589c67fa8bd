"""Issue 9's yardstick: small `.pug`-only domains (tests/domains/), each one file with its
knowledge and scenario in the `process` world, learned from scratch as a user would.

For every domain: the files check; hand-written skills (tests/domains/hand/) reach the
goal without learning, so the domain is solvable and a failure below is the learner's;
`pug learn DOMAIN -o learned.pug` reaches the goal; the learned file passes `pug check`
on its own; and a reload with `--no-learn` reaches the goal with no learning event.

What the learner on main cannot do yet is marked xfail(strict=True) with the case of
issue 9 it needs: when the learner starts passing one, the mark must go.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import pytest
from click.testing import CliRunner

from pug.cli import main

HERE = Path(__file__).parent / "domains"
DOMAINS = sorted(HERE.glob("*.pug"))
NAMES = [p.stem for p in DOMAINS]

# domain -> what the learner on main lacks for it (the case of issue 9)
LEARNER_GAPS: dict[str, str] = {
    "two-tanks": "case 5: the pump's ^from/^to links",
    "tea": "case 6: a target with :conditions and no :veracity",
    "bath": "case 6: a target's :conditions; processes with :conditions",
    "momentum": "case 7: control -> rate -> level",
    "joint": "case 7: control -> rate -> level, two goals held together",
    "kiln": "case 2/6/7: heat through a chain, then cool",
}


def _case_marks(name: str, *extra: str) -> list:
    reasons = [LEARNER_GAPS[name]] if name in LEARNER_GAPS else []
    reasons += extra
    return [pytest.mark.xfail(reason="learner: " + "; ".join(reasons), strict=True)] if reasons else []


def params(*extra: str):
    return [pytest.param(p, id=p.stem, marks=_case_marks(p.stem, *extra)) for p in DOMAINS]


def hand_skills(domain: Path) -> Path:
    return HERE / "hand" / f"{domain.stem}-skills.pug"


@dataclass
class Outcome:
    code: int
    output: str
    records: list[dict]

    @property
    def summary(self) -> dict:
        return self.records[-1] if self.records and self.records[-1]["type"] == "summary" else {}

    def learned_events(self) -> list[dict]:
        return [r for r in self.records if r["type"] == "learned"]


def pug(*args, trace: Path | None = None) -> Outcome:
    argv = [str(a) for a in args] + (["--trace", str(trace)] if trace else [])
    result = CliRunner().invoke(main, argv, catch_exceptions=False)
    records = [json.loads(line) for line in trace.read_text().splitlines()] if trace and trace.exists() else []
    return Outcome(result.exit_code, result.output, records)


_LEARNED: dict[Path, tuple[Outcome, Path]] = {}


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    """learned(domain) -> (outcome of `pug learn DOMAIN -o learned.pug`, learned.pug),
    learning each domain once for the module."""

    def _learned(domain: Path) -> tuple[Outcome, Path]:
        if domain not in _LEARNED:
            folder = tmp_path_factory.mktemp(domain.stem)
            out = folder / "learned.pug"
            _LEARNED[domain] = (pug("learn", domain, "-o", out, "-q", trace=folder / "learn.jsonl"), out)
        return _LEARNED[domain]

    return _learned


def _reached(outcome: Outcome) -> bool:
    return outcome.code == 0 and outcome.summary.get("achieved") is True


# ---------------------------------------------------------------- the domains themselves


def test_there_are_enough_domains_covering_every_case():
    """At least 14 domains, each headed by the case(s) of issue 9 it covers; cases 1-7
    each covered (issue 9, Must show)."""
    assert len(DOMAINS) >= 14
    covered: dict[int, list[str]] = {}
    for path in DOMAINS:
        head = path.read_text(encoding="utf-8").split("\n\n", 1)[0]
        assert head.startswith(";;; Issue 9, case"), f"{path.name}: no header naming its case"
        for case in re.findall(r"case (\d)", head):
            covered.setdefault(int(case), []).append(path.stem)
    assert set(range(1, 8)) <= set(covered), covered
    assert set(LEARNER_GAPS) <= set(NAMES)


@pytest.mark.parametrize("domain", DOMAINS, ids=NAMES)
def test_domain_and_hand_skills_check(domain):
    assert "(scenario " in domain.read_text() and ":world process" in domain.read_text()
    assert "(skill " not in domain.read_text(), "a domain starts with no skills"
    r = pug("check", domain, hand_skills(domain))
    assert r.code == 0, r.output


@pytest.mark.parametrize("domain", DOMAINS, ids=NAMES)
def test_hand_skills_reach_the_goal(domain, tmp_path):
    """The domain is solvable with its own processes as the world: a failure to learn
    it is the learner's, not the domain's."""
    r = pug("run", domain, "--kb", hand_skills(domain), "--no-learn", "-q", trace=tmp_path / "t.jsonl")
    assert _reached(r), (r.output, r.summary)
    assert not r.learned_events()


# ---------------------------------------------------------------- learning from scratch


@pytest.mark.parametrize("domain", params())
def test_learns_from_scratch_and_reaches_the_goal(domain, learned):
    outcome, out = learned(domain)
    assert _reached(outcome), (outcome.output, outcome.summary)
    assert outcome.summary["learned"]["skills"], "reached without learning anything"
    assert out.exists()


@pytest.mark.parametrize("domain", params())
def test_the_learned_file_checks_on_its_own(domain, learned):
    outcome, out = learned(domain)
    assert _reached(outcome), "learning did not reach the goal"
    r = pug("check", out)
    assert r.code == 0, r.output


@pytest.mark.parametrize("domain", params())
def test_a_reload_reaches_the_goal_without_learning(domain, learned, tmp_path):
    outcome, out = learned(domain)
    assert _reached(outcome), "learning did not reach the goal"
    r = pug("run", domain, "--kb", out, "--no-learn", "-q", trace=tmp_path / "t.jsonl")
    assert _reached(r), (r.output, r.summary)
    assert not r.learned_events()
