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
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from click.testing import CliRunner

from pug.cli import main

HERE = Path(__file__).parent / "domains"
DOMAINS = sorted(HERE.glob("*.pug"))
NAMES = [p.stem for p in DOMAINS]

# domain -> what the learner on main lacks for it (the case of issue 9)
LEARNER_GAPS: dict[str, str] = {}


# controls a correct run never sets, because they cannot help the goal: the heater
# wired to the other room, the puck's own thruster (no process reads it), a support
# that would undo what the skill it serves is for
NEVER_SET: dict[str, list[tuple[str, str]]] = {
    "fridge": [("S1", "power")],  # too warm: the heater strip would fight the compressor
    "forge": [("S1", "shovel")],  # cold coal would fight the bellows
    "cistern": [("V1", "open")],  # above the mark: feeding would fight the drain
    "heater-link": [("H1", "power")],
    "heater-link-reordered": [("H1", "power")],
    "puck": [("P1", "thrust")],
    "puck-reordered": [("P1", "thrust")],
    "troughs": [("W1", "flow"), ("W2", "flow")],  # the taps of the two other troughs
    "boiler": [("S1", "power")],  # its radiator is in the other room
    "dinner": [("S1", "heat")],  # the pot the table does not name
    "dead-supply": [("H1", "power")],  # its mains is off
    "backlink": [("H1", "power")],  # the heater the other room names
    "kinds": [("C1", "valve")],  # the cold inlet
    "middle-id": [("R2", "amp")],  # the relay not in the goal
    "irrigation": [("P2", "flow")],  # its canal is dry
    "house": [("B1", "burner")],  # the boiler of the other house
    "owner": [("F1", "speed")],  # the fan in the room the guest is not in
    "twin-feed": [("P1", "drive")],  # its power is off
    "transfer": [("P2", "speed")],  # the pump the wrong way
    "circuit": [("P1", "flow")],  # the pump on the other ^circuit
    "mobile": [("B1", "tap"), ("B2", "tap")],  # filling either of the first two unbalances it
    "hutch": [("L2", "watts")],  # the lamp over the other hutch
    "cascade": [("T4", "sluice"), ("T5", "sluice")],  # T4 feeds T3 but is dry; T5 feeds T1
    "modes": [("D1", "fan")],  # its ^mode is off
    "rainfeed": [("B1", "drain")],  # it can only drain: run backward it does nothing, the rain fills
}


# chains (case 7) that must stop at the goal: (level entity, its attribute, mark entity,
# its attribute, how far past the mark the goal's region reaches)
STOPS: dict[str, tuple[str, str, str, str, float]] = {
    "momentum": ("C1", "position", "M1", "position", 0.04),
    "joint": ("J1", "angle", "S1", "angle", 0.9),
    "winch": ("L1", "height", "K1", "height", 0.03),
    "header-tank": ("T1", "volume", "M1", "volume", 0.04),
    "train": ("T1", "position", "S1", "position", 12.0),
    "nanostage": ("P1", "x", "K1", "x", 0.00002),
    "gearbox": ("T1", "x", "K1", "x", 0.04),
    "coast": ("C1", "position", "M1", "position", 0.04),
    "flywheel": ("W1", "angle", "S1", "angle", 0.9),
    "hover": ("C1", "y", "F1", "y", 0.04),
    "barrow": ("B1", "x", "T1", "x", 0.03),
    "ladle": ("L1", "depth", "M1", "depth", 0.03),
    "boom": ("K1", "heading", "Z1", "heading", 0.6),
    "sled": ("S1", "x", "H1", "x", 0.05),
    "gantry": ("H1", "depth", "B1", "depth", 0.05),
    "tram": ("T1", "x", "P1", "x", 0.1),
    "conveyor-belt": ("P1", "x", "K1", "x", 0.05),
    "helipad": ("H1", "x", "P1", "x", 0.04),
    "hill": ("C1", "x", "S1", "x", 0.2),
}

# chains that reach the goal but not without passing the mark (docs/learning.md §7)
OVERSHOOT_GAPS: dict[str, str] = {}


def _case_marks(name: str, *extra: str) -> list:
    reasons = [LEARNER_GAPS[name]] if name in LEARNER_GAPS else []
    reasons += extra
    return [pytest.mark.xfail(reason="learner: " + "; ".join(reasons), strict=True)] if reasons else []


def _group(name: str):
    """A domain's tests (and its reordered copy's) run in one process under xdist, so
    the `learned` fixture learns it once for all of them."""
    return pytest.mark.xdist_group(name.removesuffix("-reordered"))


def params(*extra: str):
    return [pytest.param(p, id=p.stem, marks=[*_case_marks(p.stem, *extra), _group(p.stem)]) for p in DOMAINS]


def hand_skills(domain: Path) -> Path:
    return HERE / "hand" / f"{domain.stem}-skills.pug"


@dataclass
class Outcome:
    code: int
    output: str
    stdout: str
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
    return Outcome(result.exit_code, result.output, result.stdout, records)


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
        cases = re.findall(r"case (\d)", head)
        assert head.startswith(";;; Issue 9, case") and cases, f"{path.name}: no header naming its case"
        for case in cases:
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


@pytest.mark.parametrize("domain", [p for p in params() if p.values[0].stem in NEVER_SET])
def test_only_the_entity_that_can_help_is_driven(domain, learned):
    """Case 5: the learned skill drives the heater wired to the goal's room (the
    puck's striker), never its twin of the same type."""
    outcome, _ = learned(domain)
    assert _reached(outcome), "learning did not reach the goal"
    for ident, attr in NEVER_SET[domain.stem]:
        used = [r["cycle"] for r in outcome.records if r["type"] == "cycle" and r["controls"].get(ident, {}).get(attr)]
        assert not used, f"{ident} ^{attr} set on cycles {used[:5]}"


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


def _overshoot_marks(name: str) -> list:
    reason = OVERSHOOT_GAPS.get(name)
    return [pytest.mark.xfail(reason=f"learner: {reason}", strict=True)] if reason else []


def overshoot(records: list[dict], stop: tuple[str, str, str, str, float]) -> float:
    """How far the level went past the mark, on the far side from where it started."""
    level, attr, mark, mark_attr, _tol = stop
    cycles = [r["entities"] for r in records if r["type"] == "cycle"]
    goal = cycles[0][mark][mark_attr]
    side = 1.0 if goal >= cycles[0][level][attr] else -1.0
    return max(side * (e[level][attr] - goal) for e in cycles)


@pytest.mark.parametrize(
    "domain",
    [
        pytest.param(p.values[0], id=p.id, marks=[*p.marks, *_overshoot_marks(p.values[0].stem)])
        for p in params()
        if p.values[0].stem in STOPS
    ],
)
def test_a_chain_stops_at_the_goal_without_overshooting(domain, learned):
    """Case 7: learned through control -> rate -> level, the skills brake in time: the
    level never passes the mark by more than the goal's own region reaches."""
    outcome, _ = learned(domain)
    assert _reached(outcome), "learning did not reach the goal"
    stop = STOPS[domain.stem]
    assert overshoot(outcome.records, stop) <= stop[4]


@pytest.mark.parametrize("mark", [-2.5, -0.7, 0.4, 1.6, 2.9])
def test_the_cart_parks_at_any_mark_without_overshooting(mark, tmp_path):
    """momentum.pug with the mark elsewhere, learned from scratch each time."""
    scenario = tmp_path / "mark.pug"
    scenario.write_text(
        f'(include "{HERE / "momentum.pug"}")\n(scenario elsewhere :world process\n'
        f"  :entities ((cart ^id C1 ^position 0.0 ^velocity 0.0) (mark ^id M1 ^position {mark}))\n"
        "  :goals ((parked ^id (C1 M1))) :max-cycles 300)\n"
    )
    r = pug("learn", scenario, "-o", tmp_path / "learned.pug", "-q", trace=tmp_path / "t.jsonl")
    assert _reached(r), (r.output, r.summary)
    stop = STOPS["momentum"]
    assert overshoot(r.records, stop) <= stop[4]


def _forms_only(text: str) -> list[str]:
    """The learned forms, without comments and includes (which name where it was run)."""
    return [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith((";", "(include"))]


@pytest.mark.parametrize("domain", params())
def test_learning_again_writes_the_same_forms(domain, learned, tmp_path):
    """Learning is deterministic and keeps nothing from one run to the next: the same
    domain learned again in this process gives the same forms."""
    outcome, out = learned(domain)
    assert _reached(outcome), "learning did not reach the goal"
    again = tmp_path / "again.pug"
    r = pug("learn", domain, "-o", again, "-q")
    assert r.code == 0, r.output
    assert _forms_only(again.read_text(encoding="utf-8")) == _forms_only(out.read_text(encoding="utf-8"))


@pytest.mark.slow
@pytest.mark.parametrize("domain", params())
def test_learning_in_another_process_writes_the_same_forms(domain, learned, tmp_path):
    """... and does not hang on the order of sets: another process, another hash seed."""
    outcome, out = learned(domain)
    assert _reached(outcome), "learning did not reach the goal"
    again = tmp_path / "again.pug"
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    cmd = [sys.executable, "-m", "pug.cli", "learn", str(domain), "-o", str(again), "-q"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert _forms_only(again.read_text(encoding="utf-8")) == _forms_only(out.read_text(encoding="utf-8"))


@pytest.mark.parametrize("domain", params())
def test_learned_knowledge_on_stdout_checks_where_it_is_saved(domain, tmp_path, monkeypatch):
    """Case 9: without -o, stdout holds only .pug text (the story goes to stderr), and
    its includes resolve from the current directory."""
    monkeypatch.chdir(tmp_path)
    r = pug("learn", domain)
    assert r.code == 0, r.output
    assert "(skill " in r.stdout
    Path("saved.pug").write_text(r.stdout, encoding="utf-8")
    checked = pug("check", "saved.pug")
    assert checked.code == 0, checked.output


# ---------------------------------------------------------------- incremental and order-free


def _too_hot(tmp_path: Path) -> Path:
    """thermostat-heat's domain with the room starting too hot instead."""
    hot = tmp_path / "too-hot.pug"
    hot.write_text(
        f'(include "{HERE / "thermostat-heat.pug"}")\n(scenario too-hot :world process\n'
        "  :entities ((room ^id K1 ^temperature 28.0 ^outside 8.0) (heat-pump ^id H1 ^room K1))\n"
        "  :goals ((comfortable ^id K1)) :threshold 0.9 :max-cycles 200)\n"
    )
    return hot


@_group("thermostat-heat")
def test_a_skill_for_one_sign_never_blocks_the_other(learned, tmp_path):
    """Case 2: with what was learned for a room too cold loaded, a room too hot learns
    the other sign (and reuses nothing that would heat it further)."""
    outcome, out = learned(HERE / "thermostat-heat.pug")
    assert _reached(outcome), "learning did not reach the goal"
    r = pug("learn", _too_hot(tmp_path), "--kb", out, "-o", tmp_path / "more.pug", "-q", trace=tmp_path / "t.jsonl")
    assert _reached(r), (r.output, r.summary)
    skills = [e for e in r.learned_events() if e["kind"] == "skill"]
    assert skills and all("^power -" in e["source"] for e in skills), [e["source"] for e in skills]


def test_a_scenario_that_includes_a_domain_learns_a_file_that_checks(tmp_path):
    """Case 9: a user's own scenario beside a one-file domain (including it): the learned
    file includes what it builds on and passes `pug check` alone; loaded again beside
    the scenario, which reaches the domain (and its scenario) a second time, it runs
    the user's scenario unambiguously and reaches the goal without learning."""
    out = tmp_path / "learned.pug"
    hot = _too_hot(tmp_path)
    r = pug("learn", hot, "-o", out, "-q")
    assert r.code == 0, r.output
    assert '(include "' in out.read_text(encoding="utf-8")
    checked = pug("check", out)
    assert checked.code == 0, checked.output
    again = pug("run", hot, "--kb", out, "--no-learn", "-q", trace=tmp_path / "again.jsonl")
    assert _reached(again), (again.output, again.summary)
    assert again.records[0]["type"] == "header" and again.records[0]["scenario"] == "too-hot"


@_group("thermostat-heat")
def test_learning_into_the_file_it_reads_never_loses_a_form(learned, tmp_path):
    """Case 9: `-o` naming a file that is also a `--kb` merges (both signs' skills, and
    the file checks) or refuses (exit 2, the file untouched); it never loses a form."""
    outcome, out = learned(HERE / "thermostat-heat.pug")
    assert _reached(outcome), "learning did not reach the goal"
    mine = tmp_path / "mine.pug"
    mine.write_text(out.read_text(encoding="utf-8").replace(str(out.parent), str(tmp_path)), encoding="utf-8")
    before = mine.read_text(encoding="utf-8")
    assert pug("check", mine).code == 0
    r = pug("learn", _too_hot(tmp_path), "--kb", mine, "-o", mine, "-q")
    after = mine.read_text(encoding="utf-8")
    if r.code == 2:
        assert after == before, "refused, yet the file changed"
        return
    assert r.code == 0, r.output
    assert "^power +" in after and "^power -" in after
    assert after.count("(skill ") == before.count("(skill ") + 1
    checked = pug("check", mine)
    assert checked.code == 0, checked.output


REORDERED = [(HERE / p.name.replace("-reordered", ""), p) for p in DOMAINS if p.stem.endswith("-reordered")]


def _skill_shapes(outcome: Outcome) -> list[str]:
    """Learned skills up to names: their :control and :target lines, variables blanked."""
    return sorted(
        re.sub(r"\?[\w-]+", "?", line.strip())
        for e in outcome.learned_events()
        if e["kind"] == "skill"
        for line in e["source"].splitlines()
        if line.strip().startswith((":control", ":target"))
    )


@pytest.mark.parametrize(
    ("base", "reordered"),
    [
        pytest.param(b, r, id=r.stem, marks=[*_case_marks(b.stem), *_case_marks(r.stem), _group(b.stem)])
        for b, r in REORDERED
    ],
)
def test_the_order_of_elements_never_changes_the_result(base, reordered, learned):
    """Case 5: a domain and its copy with every :elements list (and the entities) in
    the other order learn the same skills up to names and run the same number of
    cycles."""
    a, _ = learned(base)
    b, _ = learned(reordered)
    assert _reached(a) and _reached(b)
    assert a.summary["cycles"] == b.summary["cycles"]
    assert _skill_shapes(a) and _skill_shapes(a) == _skill_shapes(b)


# ---------------------------------------------------------------- random starts

FAMILIES = sorted((HERE / "families").glob("*.pug"))

# families whose domain's own scenario is learned, but not every random start
FAMILY_GAPS: dict[str, str] = {}


def _family_marks(name: str) -> list:
    reason = LEARNER_GAPS.get(name) or FAMILY_GAPS.get(name)
    return [pytest.mark.xfail(reason=f"learner: {reason}", strict=True)] if reason else []


def _family_params():
    return [pytest.param(f, id=f.stem, marks=_family_marks(f.stem)) for f in FAMILIES]


def _sweep(family: Path, n: int, folder: Path, seed: int = 0) -> None:
    r = pug("sweep", family, "--n", n, "--seed", seed, "--workers", 1, "-q", "-o", folder)
    failures = sorted(p.name for p in (folder / "failures").glob("*.pug")) if (folder / "failures").exists() else []
    assert r.code == 0 and not failures, (r.output, failures)


def test_every_family_is_a_domain_of_its_own_name():
    assert FAMILIES and all((HERE / f.name).exists() for f in FAMILIES)


@pytest.mark.parametrize("family", _family_params())
def test_random_starts_learn_from_scratch(family, tmp_path):
    """The scenario is one instance: from random starts (either side of a set-point,
    gates part open, either wiring) learning from scratch still reaches the goal, so a
    learner fitted to the one scenario fails here."""
    _sweep(family, 10, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize(
    "family", [f for f in FAMILIES if f.stem not in LEARNER_GAPS and f.stem not in FAMILY_GAPS], ids=lambda f: f.stem
)
def test_many_random_starts_learn_from_scratch(family, tmp_path, request):
    """More starts, each learning from scratch: seeds 10.. (the test above ran 0-9),
    10 of them by default (seeds 10-19), to keep CI's whole suite in minutes;
    `pytest --family-starts 200 -k many_random` runs 200."""
    _sweep(family, request.config.getoption("--family-starts"), tmp_path, seed=10)
