"""The public Python API (CONTRACT §7, docs/api.md), used only as a user would:
`import pug`, a world written here in Python, knowledge written in .pug."""

from __future__ import annotations

import inspect
import io
import json
import random
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pug

DOCS = Path(__file__).resolve().parent.parent / "docs" / "api.md"

# The drone example of docs/api.md, word for word (test_the_docs_show_this_example).
DRONE_PUG = """\
;;; A drone on a vertical line must climb to a pad's altitude (docs/api.md).
(control drone ^climb :max 1.0)  ; full power climbs 0.2 m a cycle

(process (fly ?d)
  :elements ((drone ^id ?d ^climb ?c))
  :changes ((drone ^id ?d ^altitude (* 0.2 ?c))))

;; 1 within 5 cm of the pad's altitude, falling linearly to 0 ten metres away.
(concept (drone-at ^id (?d ?p) ^gap ?g)
  :elements ((drone ^id ?d ^altitude ?z) (pad ^id ?p ^altitude ?h))
  :binds ((?g (abs (- ?h ?z))))
  :veracity (cond ((<= ?g 0.05) 1.0) ((>= ?g 10.0) 0.0) (t (- 1.0 (/ (- ?g 0.05) 9.95)))))

(motive (drone-at ^id (?d ?p))
  :function 10.0
  :type achievement)

(scenario climb
  :world process
  :entities ((drone ^id D1 ^altitude 0.0) (pad ^id P1 ^altitude 12.0))
  :goals ((drone-at ^id (D1 P1)))
  :max-cycles 500)
"""


class Drone(pug.World):
    """A drone on a vertical line. ^climb in [-1, 1] lifts it 0.2 m a cycle at full
    power; gusts push it up or down by up to 1 cm; the ground stops it."""

    def __init__(self, pad=12.0, seed=0):
        self.pad = pad
        self.rng = random.Random(seed)
        self.reset()

    def reset(self):
        self.altitude, self.climb = 0.0, 0.0

    def perceive(self):
        return {
            "drone": [{"id": "D1", "altitude": self.altitude, "climb": self.climb}],
            "pad": [{"id": "P1", "altitude": self.pad}],
        }

    def act(self, controls):
        self.climb = max(-1.0, min(1.0, controls.get(("D1", "climb"), 0.0)))

    def step(self):
        gust = self.rng.uniform(-0.01, 0.01)
        self.altitude = max(0.0, self.altitude + 0.2 * self.climb + gust)


def _skill_names(kb):
    return [f.name for f in kb.learned if type(f).__name__ == "Skill"]


@pytest.fixture
def drone_file(tmp_path):
    path = tmp_path / "drone.pug"
    path.write_text(DRONE_PUG, encoding="utf-8")
    return path


def test_a_world_written_in_python_is_learned_from_scratch(drone_file):
    kb = pug.load(drone_file)
    world = Drone(pad=12.0)
    agent = pug.Agent(kb, world=world)  # the file's only scenario; learning on
    first = agent.step()
    assert first.cycle == 0
    (skill,) = _skill_names(kb)  # learned on this first cycle, at the retrieval failure
    assert first.intentions == [f"({skill} D1 P1)"]  # learned at cycle 0
    assert first.controls == {("D1", "climb"): 1.0}  # veracity 0, ten metres away: full power
    assert first.beliefs["(drone-at ^id (D1 P1))"] == 0.0
    result = agent.run()
    assert result.achieved and result.reason == "goals achieved"
    assert result.learned_skills == [skill] and len(result.learned_concepts) == 1  # and its affordance
    assert abs(world.altitude - 12.0) <= 0.15 + 0.01  # veracity 0.99, plus a gust
    assert result.cycles < 500
    source = agent.learned_source()
    assert f"(skill ({skill} ?d ?p)" in source and "^climb +" in source  # climbing raises drone-at


def test_what_one_agent_learned_serves_the_next(drone_file):
    kb = pug.load(drone_file)
    world = Drone(seed=1)
    agent = pug.Agent(kb, world=world)
    assert agent.run().achieved
    agent.reset()  # a second episode: the world back at the ground, the learned skill kept
    assert world.altitude == 0.0 and agent.cycle == 0 and agent.episode == 2
    second = agent.run()
    assert second.achieved and len(kb.learned) == 4  # a skill, its affordance, its target as two functions
    again = pug.Agent(kb, world=Drone(seed=2), learn=False).run()
    assert again.achieved and again.learned_skills == _skill_names(kb)  # kb's learned forms, none new
    assert len(kb.learned) == 4  # nothing new


@settings(max_examples=6, deadline=None)
@given(pad=st.floats(0.5, 20.0), seed=st.integers(0, 10**6))
def test_the_drone_reaches_any_pad_it_can(tmp_path_factory, pad, seed):
    path = tmp_path_factory.mktemp("drone") / "drone.pug"
    path.write_text(DRONE_PUG, encoding="utf-8")
    world = Drone(pad=pad, seed=seed)
    agent = pug.Agent(pug.load(path), world=world)
    while not agent.done:
        record = agent.step()
        assert all(-1.0 <= v <= 1.0 for v in record.controls.values())  # clamped to :max
    assert agent.result.achieved
    assert abs(world.altitude - pad) <= 0.15 + 0.01


def test_the_scenarios_own_world_when_none_is_given():
    kb = pug.load(pug.bundled("scenarios/approach.pug"), pug.bundled("kb/rover-skills.pug"))
    agent = pug.Agent(kb, scenario="approach", learn=False)
    first = agent.step()
    assert first.beliefs["(robot-at ^id (R1 O1))"] == pytest.approx(0.755)
    assert first.intentions == ["(move-to R1 O1)"]
    # the control rule S x M x (1 - V): +1 x 0.1 x (1 - 0.755)
    assert first.controls == {("R1", "move-rate"): pytest.approx(0.0245)}
    records = [first]
    while not agent.done:
        records.append(agent.step())
    assert [r.cycle for r in records] == list(range(agent.result.cycles + 1))
    assert [r.done for r in records] == [False] * agent.result.cycles + [True]
    assert agent.result.achieved and agent.result.cycles == 319  # docs/architecture.md
    assert pug.Agent(kb, scenario="approach", learn=False).run() == agent.result


def test_stepping_after_the_end_is_a_user_error():
    kb = pug.load(pug.bundled("scenarios/approach.pug"))
    agent = pug.Agent(kb, learn=False, max_cycles=3)
    result = agent.run()
    assert not result.achieved
    with pytest.raises(pug.PugError, match="the run is over"):
        agent.step()


def test_mistakes_are_pug_errors(drone_file, tmp_path):
    with pytest.raises(pug.PugError) as missing:
        pug.load(tmp_path / "nowhere.pug")
    assert "nowhere.pug:1:1: error: cannot read file" in str(missing.value)
    broken = tmp_path / "broken.pug"
    broken.write_text("(concept (x ^id ?a)\n  :elements ((y ^id ?a))\n", encoding="utf-8")
    with pytest.raises(pug.PugError) as syntax:
        pug.load(broken)
    assert syntax.value.span.file.endswith("broken.pug")
    kb = pug.load(drone_file)
    with pytest.raises(pug.PugError, match="did you mean 'climb'"):
        pug.Agent(kb, scenario="climbs", world=Drone())
    two = pug.load(pug.bundled("scenarios/approach.pug"), pug.bundled("scenarios/turn-and-approach.pug"))
    with pytest.raises(pug.PugError, match="several scenarios"):
        pug.Agent(two)


def test_load_refuses_what_pug_check_refuses(tmp_path):
    # parses, but names a variable the elements never bind: pug check's error, with its position
    bad = tmp_path / "unbound.pug"
    bad.write_text(
        "(concept (high ^id ?d)\n  :elements ((drone ^id ?d ^altitude ?z))\n  :veracity (- 1.0 ?w))\n",
        encoding="utf-8",
    )
    with pytest.raises(pug.PugError) as checked:
        pug.load(bad)
    assert "unbound.pug:3:" in str(checked.value) and "?w" in str(checked.value)


def test_learned_source_checks_and_runs_on_its_own(drone_file, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # its includes are relative to the current directory
    kb = pug.load(drone_file)
    assert pug.Agent(kb, world=Drone(seed=3)).run().achieved
    learned = tmp_path / "learned.pug"
    learned.write_text(pug.Agent(kb, world=Drone()).learned_source(), encoding="utf-8")
    assert '(include "drone.pug")' in learned.read_text(encoding="utf-8")
    again = pug.load(learned)  # checked: the learned forms find the concepts and controls they use
    result = pug.Agent(again, world=Drone(seed=4), learn=False).run()
    assert result.achieved and result.intentions_used == _skill_names(kb) and not result.learned_skills


class _Broken(Drone):
    def perceive(self):
        return [("D1", self.altitude)]


def test_a_world_that_returns_bad_percepts_is_told_so(drone_file):
    agent = pug.Agent(pug.load(drone_file), world=_Broken())
    with pytest.raises(pug.PugError, match=r"_Broken.perceive\(\) must return"):
        agent.step()

    class Blind:
        def perceive(self):
            return {}

    with pytest.raises(pug.PugError, match=r"Blind has no act\(\)"):
        pug.Agent(pug.load(drone_file), world=Blind())


def test_the_docs_show_this_example(drone_file):
    text = DOCS.read_text(encoding="utf-8")
    assert DRONE_PUG in text
    assert inspect.getsource(Drone) in text
    # and what it prints, as the docs show it
    agent = pug.Agent(pug.load(drone_file), world=Drone(pad=12.0))
    first = agent.step()
    result = agent.run()
    assert f"# {first.intentions} {first.controls}" in text
    assert f"# {result.achieved} {result.cycles} {result.learned_skills}" in text


def test_the_trace_is_the_one_pug_run_writes(pug_cli, tmp_path):
    path = pug.bundled("scenarios/cart.pug")
    stream = io.StringIO()
    agent = pug.Agent(pug.load(path), trace=stream)
    learned = []
    agent.subscribe(learned.append, ["learned"])
    agent.run()
    assert pug_cli("run", path, "-q", "--trace", tmp_path / "t.jsonl").code == 0
    ours = [json.loads(line) for line in stream.getvalue().splitlines()]
    theirs = [json.loads(line) for line in (tmp_path / "t.jsonl").read_text(encoding="utf-8").splitlines()]
    assert [r["type"] for r in ours] == [r["type"] for r in theirs]
    assert ours[1:] == theirs[1:]  # the header differs only in the command's options
    assert [r["name"] for r in learned] == [r["name"] for r in theirs if r["type"] == "learned"]
    assert {r["kind"] for r in learned} == {"skill", "concept"}
