"""Learning (issue 5): analytical acquisition of skills and affordance concepts, §4-§5."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from layouts import min_clearance, run_traced, write_layout

from pug import algebra, scope
from pug.cli import main
from pug.expr import compile_expr
from pug.session import bundled, make_session
from pug.simulate import Simulator
from pug.syntax import ast

SCENARIOS = bundled("scenarios")
ROVER = bundled("kb/rover.pug")


def run(path, kbs=(), learn=True, tmp_path=None):
    session, result, trace = run_traced(path, kbs, learn=learn, folder=tmp_path)
    records = [json.loads(line) for line in trace.read_text().splitlines()]
    return session, result, records


def learned(records, kind=None):
    return [r for r in records if r["type"] == "learned" and (kind is None or r["kind"] == kind)]


def skill(session, name) -> ast.Skill:
    return session.kb.skills[name]


def control_of(s: ast.Skill) -> tuple[str, str]:
    [pattern] = s.control
    [slot] = [x for x in pattern.slots if x.attr != "id"]
    return slot.attr, slot.value.name


def cycles(records):
    return [r for r in records if r["type"] == "cycle"]


# ---------------------------------------------------------------- the paper's three demonstrations


def test_approach_as_in_section_5_2(tmp_path):
    """§5.2: no skill for robot-at, so learning builds one skill (move-rate, sign +) and
    one affordance concept; the affordance is 1.0 at once and the robot goes straight."""
    session, result, records = run(SCENARIOS / "approach.pug", tmp_path=tmp_path)
    assert result.achieved
    assert [r["kind"] for r in learned(records)] == ["concept", "skill"]
    [s] = [session.kb.skills[n] for n in result.learned_skills]
    assert control_of(s) == ("move-rate", "+")
    assert s.target == ast.Pattern("robot-at", (ast.Slot("id", ast.Tuple((ast.Var("r"), ast.Var("o")))),))
    assert s.conditions[0].type == result.learned_concepts[0]
    first = records[[r["type"] for r in records].index("intention-started")]
    assert first["cycle"] == 0 and "affordance 1.000" in first["reason"]
    ys = {round(c["entities"]["R1"]["y"], 9) for c in cycles(records)}
    assert ys == {5.0}  # straight to the target (Figure 1 (a))
    assert records[1] == {  # after the header
        "type": "retrieval-failure",
        "cycle": 0,
        "goal": "(robot-at ^id (R1 O1))",
        "where": "task-planning",
    }


def test_turn_and_approach_as_in_section_5_3(tmp_path):
    """§5.3: move-to's affordance is 0 at 90 degrees, so a second skill is learned for the
    affordance itself (turn-rate, sign +: the object is to the right), with its own
    affordance concept; turning runs alone first, then both run in parallel."""
    session, result, records = run(SCENARIOS / "turn-and-approach.pug", tmp_path=tmp_path)
    assert result.achieved
    assert len(result.learned_skills) == 2 and len(result.learned_concepts) == 2
    move, turn = (skill(session, n) for n in result.learned_skills)
    assert control_of(move) == ("move-rate", "+")
    assert control_of(turn) == ("turn-rate", "+")
    assert turn.target.type == move.conditions[0].type  # recursion through the affordance
    per_cycle = [c["controls"].get("R1", {}) for c in cycles(records)]
    assert per_cycle[0].get("turn-rate", 0) > 0 and per_cycle[0].get("move-rate", 0) == 0
    assert any(c.get("turn-rate", 0) != 0 and c.get("move-rate", 0) != 0 for c in per_cycle)
    for c in per_cycle:
        assert abs(c.get("move-rate", 0)) <= 0.1 and abs(c.get("turn-rate", 0)) <= 5.0
    final = cycles(records)[-1]["entities"]
    r, o = final["R1"], final["O1"]
    assert math.hypot(r["x"] - o["x"], r["y"] - o["y"]) <= 0.65


def test_avoid_obstacles_as_in_section_5_4(tmp_path):
    """§5.4: after move-to, motion planning predicts a collision with O1 and learns a skill
    whose target is (not (in-collision-cone ...)) with turn-rate and sign +, then,
    recursively for that skill's affordance, the supporting move-rate + (the cone is
    angular, so moving on takes an obstacle off to one side out of it); the robot
    reaches O4 without touching any obstacle."""
    session, result, records = run(SCENARIOS / "avoid-obstacles.pug", tmp_path=tmp_path)
    assert result.achieved and result.collisions == 0
    skills = [skill(session, n) for n in result.learned_skills]
    # the avoidance is learned for the cone; the rover kb's margin (robot-too-close, issue
    # 13) may get its own skill too, learned where motion planning first predicts it
    negated = [s for s in skills if isinstance(s.target, ast.Not) and s.target.pattern.type != "robot-too-close"]
    assert negated and all(s.target.pattern.type == "in-collision-cone" for s in negated)
    first_avoid = negated[0]
    assert control_of(first_avoid) == ("turn-rate", "+")
    events = {r["name"]: r for r in learned(records, "skill")}
    assert events[first_avoid.name]["goal"] == "(not (in-collision-cone ^id (R1 O1)))"
    assert events[first_avoid.name]["where"] == "motion-planning"
    supporting = [
        s for s in skills if not isinstance(s.target, ast.Not) and s.target.type == first_avoid.conditions[0].type
    ]
    assert supporting and control_of(supporting[0]) == ("move-rate", "+")  # "out of the cone more rapidly"
    trace = tmp_path / "trace.jsonl"
    assert min_clearance(trace) > 0.0


# ---------------------------------------------------------------- written out, reloaded


def test_learned_file_checks_and_reruns_the_same_trajectory_without_learning(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    scenario = str(SCENARIOS / "turn-and-approach.pug")
    r = runner.invoke(main, ["learn", scenario, "-o", "L.pug", "--trace", "a.jsonl", "-q"])
    assert r.exit_code == 0, r.output
    text = Path("L.pug").read_text()
    assert text.count("(skill ") == 2 and text.count("(concept ") == 2
    assert "; learned by pug: scenario turn-and-approach, cycle 0" in text
    assert runner.invoke(main, ["check", "L.pug"]).exit_code == 0
    r = runner.invoke(main, ["run", scenario, "--kb", "L.pug", "--no-learn", "--trace", "b.jsonl", "-q"])
    assert r.exit_code == 0, r.output

    def path(name):
        recs = [json.loads(line) for line in Path(name).read_text().splitlines()]
        return recs, [(c["entities"]["R1"]["x"], c["entities"]["R1"]["y"]) for c in cycles(recs)]

    a_recs, a = path("a.jsonl")
    b_recs, b = path("b.jsonl")
    assert a == b
    assert not learned(b_recs) and not [x for x in b_recs if x["type"] == "retrieval-failure"]


def test_learn_refuses_to_overwrite_a_hand_written_file(tmp_path, monkeypatch):
    """...and refuses before the run, not after it: the trace holds no cycle."""
    monkeypatch.chdir(tmp_path)
    Path("mine.pug").write_text("; my own knowledge\n")
    r = CliRunner().invoke(
        main, ["learn", str(SCENARIOS / "approach.pug"), "-o", "mine.pug", "-q", "--trace", "t.jsonl"]
    )
    assert r.exit_code == 2
    assert "mine.pug:1:1: error: refusing to overwrite" in r.output and "--force replaces it" in r.output
    assert Path("mine.pug").read_text() == "; my own knowledge\n"
    records = (
        [json.loads(line) for line in Path("t.jsonl").read_text().splitlines()] if Path("t.jsonl").exists() else []
    )
    assert not [x for x in records if x["type"] == "cycle"]


def test_learn_onto_a_loaded_file_says_force_merges(tmp_path, monkeypatch):
    """-o naming a file that is also loaded (a --kb) is refused with what --force does
    there: merge, never replace (issue 9 point 9: it never loses a form)."""
    monkeypatch.chdir(tmp_path)
    Path("mine.pug").write_text("; my own knowledge\n(concept (lit ^id ?x) :elements ((robot ^id ?x)))\n")
    before = Path("mine.pug").read_text()
    r = CliRunner().invoke(main, ["learn", str(SCENARIOS / "approach.pug"), "--kb", "mine.pug", "-o", "mine.pug", "-q"])
    assert r.exit_code == 2
    assert "mine.pug:1:1: error: refusing to write into" in r.output and "--force merges" in r.output
    assert "replaces" not in r.output and Path("mine.pug").read_text() == before
    r = CliRunner().invoke(
        main, ["learn", str(SCENARIOS / "approach.pug"), "--kb", "mine.pug", "-o", "mine.pug", "-q", "--force"]
    )
    assert r.exit_code == 0, r.output
    merged = Path("mine.pug").read_text()
    assert merged.startswith(before) and "(skill (move-plus-to-robot-at" in merged


def test_learn_prints_to_stdout_by_default(tmp_path):
    r = CliRunner().invoke(main, ["learn", str(SCENARIOS / "approach.pug"), "-q"])
    assert r.exit_code == 0
    assert "(skill (move-plus-to-robot-at ?r ?o)" in r.output


# ---------------------------------------------------------------- incremental, piecemeal


def _mirrored(tmp_path) -> Path:
    """turn-and-approach with the target to the robot's left instead of its right."""
    path = tmp_path / "left.pug"
    path.write_text(
        f'(include "{ROVER}")\n(scenario left :world rover2d\n'
        "  :entities ((robot ^id R1 ^x 2.0 ^y 5.0 ^heading -90.0 ^radius 0.15 ^fuel 50.0)\n"
        "             (object ^id O1 ^type target ^x 5.0 ^y 5.0 ^radius 0.4))\n"
        "  :goals ((robot-at ^id (R1 O1))))\n"
    )
    return path


def test_a_target_on_the_left_adds_only_a_left_turn(tmp_path, monkeypatch):
    """§4.1 and §4.4: with what was learned for a target on the right loaded, a target on
    the left adds one skill (turn-rate, sign -) and its affordance, reusing move-to."""
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    assert runner.invoke(main, ["learn", str(SCENARIOS / "turn-and-approach.pug"), "-o", "R.pug", "-q"]).exit_code == 0
    r = runner.invoke(
        main, ["learn", str(_mirrored(tmp_path)), "--kb", "R.pug", "-o", "L.pug", "-q", "--trace", "t.jsonl"]
    )
    assert r.exit_code == 0, r.output
    recs = [json.loads(line) for line in Path("t.jsonl").read_text().splitlines()]
    new = learned(recs)
    assert [x["kind"] for x in new] == ["concept", "skill"]
    assert new[1]["name"] == "turn-minus-for-move-plus"
    used = {i for c in cycles(recs) for i in c["intentions"]}
    assert "(move-plus-to-robot-at R1 O1)" in used


def test_the_same_situation_learns_nothing_twice(tmp_path):
    session, result, _ = run(SCENARIOS / "approach.pug", tmp_path=tmp_path)
    state = session.agent.inference.infer(session.agent.world.perceive())
    goal = session.agent.goals[0]
    assert session.learner.acquire(goal, state, frozenset()) == []


# ---------------------------------------------------------------- knowledge drives behaviour


def test_reversing_the_turn_process_reverses_the_learned_sign(tmp_path):
    """Nothing about turning is built in: if the knowledge says a positive turn moves
    objects to the right, the learner turns the other way for the same situation."""
    kb = tmp_path / "rover-mirror.pug"
    kb.write_text(ROVER.read_text().replace("(* -1.0 ?t)", "(* 1.0 ?t)"))
    scenario = tmp_path / "s.pug"
    scenario.write_text((SCENARIOS / "turn-and-approach.pug").read_text().replace("../kb/rover.pug", kb.name))
    session = make_session(scenario, learn=True, max_cycles=3)
    session.agent.run()
    turn = [s for s in session.kb.skills.values() if "turn" in s.name]
    assert [control_of(s) for s in turn] == [("turn-rate", "-")]


# ---------------------------------------------------------------- fails clearly, bounded


def test_no_process_for_the_goal_fails_clearly(tmp_path):
    """A goal on an attribute no process changes: say so, record it, exit 1."""
    kb = tmp_path / "k.pug"
    kb.write_text(
        "(control robot ^move-rate :max 0.1)\n"
        "(concept (glowing ^id ?o) :elements ((object ^id ?o ^brightness ?b)) :veracity ?b)\n"
        "(process (drive ?r) :elements ((robot ^id ?r ^move-rate ?m ^x ?x)) :changes ((robot ^id ?r ^x ?m)))\n"
        "(scenario glow :world process :entities ((robot ^id R1 ^x 0.0) (object ^id O1 ^brightness 0.0))\n"
        "  :goals ((glowing ^id O1)))\n"
    )
    r = CliRunner().invoke(main, ["run", str(kb), "--trace", str(tmp_path / "t.jsonl")])
    assert r.exit_code == 1
    assert "no process changes ^brightness of object" in r.output
    recs = [json.loads(line) for line in (tmp_path / "t.jsonl").read_text().splitlines()]
    [failure] = [x for x in recs if x["type"] == "learning-failure"]
    assert failure["goal"] == "(glowing ^id O1)" and "no process changes" in failure["message"]
    assert recs[-1]["type"] == "summary" and recs[-1]["cycles"] < 50


def test_a_door_without_a_handle_fails_clearly_and_stops(tmp_path):
    """The door without a way to release its latch: nothing can ever change the latch, so
    pushing can never help; learning says so and the run stops instead of looping."""
    kb = tmp_path / "door.pug"
    text = bundled("kb/door.pug").read_text()
    kb.write_text(text[: text.index(";; Twisting")] + text[text.index("(motive") :])
    scenario = tmp_path / "s.pug"
    scenario.write_text((SCENARIOS / "door.pug").read_text().replace("../kb/door.pug", kb.name))
    r = CliRunner().invoke(main, ["run", str(scenario)])
    assert r.exit_code == 1
    assert "cannot learn: (door-open ^id D1): no control can raise 'door-open'" in r.output
    assert "^push: neither sign raises it anywhere in the reachable range" in r.output


# ---------------------------------------------------------------- other domains, only .pug


@pytest.mark.parametrize(
    ("scenario", "skills", "expect"),
    [
        ("door.pug", 2, "twist-plus-for-push-plus"),  # recursion through an affordance
        ("room.pug", 1, "power-plus-to-room-warm"),  # two processes summed (§4.5)
        ("cart.pug", 1, None),
    ],
)
def test_other_domains_learn_from_scratch(scenario, skills, expect, tmp_path):
    session, result, records = run(SCENARIOS / scenario, tmp_path=tmp_path)
    assert result.achieved, result.reason
    assert len(result.learned_skills) == skills
    if expect:
        assert expect in result.learned_skills


def test_room_affordance_sums_heating_and_cooling(tmp_path):
    session, result, _ = run(SCENARIOS / "room.pug", tmp_path=tmp_path)
    [concept] = [session.kb.concepts[n] for n in result.learned_concepts]
    nxt = next(b.expr for b in concept.binds if b.var == "next")
    ops = algebra_ops(nxt)
    assert ops >= {"*", "+"} and "?o" in _text(nxt)  # the cooling term reads the outside temperature


def algebra_ops(e):
    from pug.expr import calls

    return calls(e)


def _text(e):
    from pug.syntax.printer import _expr, _flat

    return _flat(_expr(e))


# ---------------------------------------------------------------- affordance soundness


@pytest.fixture(scope="module")
def learned_rover(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rover")
    session, result, _ = run(SCENARIOS / "turn-and-approach.pug", tmp_path=tmp)
    return session


def _graded(session, predicate: str, state, ident) -> float:
    """The target's graded core (its veracity before clipping) in a state."""
    concept = session.kb.concepts[predicate]
    core = algebra.graded_core(algebra.inline_binds(concept.veracity, concept.binds))
    fn = compile_expr(core, session.agent.inference.library)
    from pug.beliefs import CPattern, match_elements

    head_ids = scope.id_vars(concept.head.get("id"))
    env0 = dict(zip(head_ids, ident if isinstance(ident, tuple) else (ident,), strict=True))
    env = next(match_elements(tuple(CPattern(p) for p in concept.elements), state.percepts, env0))
    return fn(env)


@settings(max_examples=150, deadline=None)
@given(distance=st.floats(0.7, 9.0), angle=st.floats(-179.0, 179.0))
def test_learned_affordances_are_sound(learned_rover, distance, angle):
    """affordance > 0 => one simulated step of the skill alone raises its target's graded
    veracity; affordance = 0 => it does not (§3.2)."""
    session = learned_rover
    agent = session.agent
    percepts = {
        "robot": [{"id": "R1", "radius": 0.15, "fuel": 50.0, "move-rate": 0.0, "turn-rate": 0.0}],
        "object": [{"id": "O1", "type": "target", "radius": 0.4, "distance": distance, "angle": angle}],
    }
    state = agent.inference.infer(percepts)
    sim = Simulator(agent.processor)
    for name in session.learner.keys.values():
        cskill = agent.processor.skills[name]
        for intention in cskill.instances(state):
            target = intention.target
            before = target.veracity(state)
            if before >= 1.0:
                continue
            a = cskill.affordance(intention, state)
            after_state = sim.step(state, [intention])
            gain = _graded(session, target.predicate, after_state, target.id) - _graded(
                session, target.predicate, state, target.id
            )
            if a > 0.0:
                assert gain > 0.0, (name, distance, angle, a, gain)
            else:
                assert gain <= 1e-12, (name, distance, angle, a, gain)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(20))
def test_random_layouts_learning_from_scratch(seed, tmp_path):
    path = write_layout(seed, tmp_path)
    session, result, records = run(path, tmp_path=tmp_path)
    assert result.achieved and result.collisions == 0, result.reason
    assert min_clearance(tmp_path / "trace.jsonl") > 0.0


PRIMER = Path(__file__).parent / "domains" / "primer.pug"

LEVER = """
(include "{primer}")
(control pump ^lever :max 1.0)
(process (levering ?p)
  :elements ((pump ^id ?p ^lever ?k ^prime ?r))
  :changes ((pump ^id ?p ^prime (* 0.3 (max 0.0 ?k) (- 1.0 ?r)))))
"""


def test_a_control_that_opens_its_own_gate_serves_its_own_affordance_only_where_nothing_else_can(tmp_path):
    """primer.pug: the stroke delivers only as far as the pump is primed, and only the
    stroke primes it. The stroke's skill waits (affordance 0 at prime 0), and with no
    other control to raise its affordance its own stroke serves it, the same way
    (`stroke-plus-for-stroke-plus`, TaskPlanner.subgoals). Given a priming lever as
    well, the support is the lever: the stroke never serves its own affordance then."""
    session, result, _ = run(PRIMER, tmp_path=tmp_path)
    assert result.achieved
    assert sorted(result.learned_skills) == ["stroke-plus-for-stroke-plus", "stroke-plus-to-bucket-full"]
    lever = tmp_path / "lever.pug"
    lever.write_text(LEVER.format(primer=PRIMER))
    session = make_session(PRIMER, [lever], learn=True)
    result = session.agent.run()
    assert result.achieved
    assert "lever-plus-for-stroke-plus" in result.learned_skills
    assert not any(n.startswith("stroke-") and "-for-" in n for n in result.learned_skills)


AQUARIUM = """
(control heater ^power :max 1.0)
(concept (warm ^id ?t)
  :elements ((tank ^id ?t ^temp ?c))
  :veracity (cond ((>= ?c 26.0) 1.0) ((<= ?c 18.0) 0.0) (t (/ (- ?c 18.0) 8.0))))
(process (cooling ?t)
  :elements ((tank ^id ?t ^temp ?c))
  :changes ((tank ^id ?t ^temp (* -0.01 (- ?c 18.0)))))
(process (heating ?h ?t)
  :elements ((heater ^id ?h ^power ?p ^tank ?t) (tank ^id ?t ^temp ?c))
  :changes ((tank ^id ?t ^temp (* 0.4 ?p))))
(motive (warm ^id ?t) :function 1.0 :type achievement)
(scenario heat-up
  :world process
  :entities ((heater ^id H1 ^tank T1) (tank ^id T1 ^temp 18.0))
  :goals ((warm ^id T1))
  :max-cycles 300)
"""

HEAT_HARD = """
(skill (heat-hard ?t ?h)
  :elements ((tank ^id ?t) (heater ^id ?h ^tank ?t))
  :control ((heater ^id ?h ^power (min 1.0 (* 50.0 $MISMATCH))))
  :target (warm ^id ?t))
"""


def test_drift_against_the_step_balances_it_short_of_the_goal(tmp_path):
    """docs/learning.md section 2: the learned step 0.4 (1 - V) meets the cooling
    0.01 x 8 V at V* = 0.4 / 0.48 = 0.833, below the 0.99 threshold, so the run ends at
    its cycle limit there; a hand-written PUG/U control of higher gain reaches it."""
    path = tmp_path / "aquarium.pug"
    path.write_text(AQUARIUM)
    session, result, _ = run(path, tmp_path=tmp_path)
    assert not result.achieved and result.reason == "cycle limit"
    assert result.learned_skills == ["power-plus-to-warm"]
    # where the step sinks to its floor the skill waits, and its own power may not serve
    # it: the heater acts on the water now, its gate is open (docs/learning.md, case 1)
    assert any("its gate is open" in f for f in result.failures), result.failures
    [(_goal, veracity)] = result.goals
    assert veracity == pytest.approx(0.4 / 0.48, abs=1e-3)
    hard = tmp_path / "hard.pug"
    hard.write_text(HEAT_HARD)
    _session, result, _ = run(path, [hard], learn=False, tmp_path=tmp_path)
    assert result.achieved


def test_the_run_tells_a_drift_balance_and_nothing_else(tmp_path, monkeypatch):
    """pug/diagnose.py: after the aquarium's stall `pug learn` says the skills' steps only
    balance the drift (held at 0.833, the cooling 0.00833 a cycle); a run that reaches
    its goal, one still rising at its cycle limit and one with no drift say nothing."""
    monkeypatch.chdir(tmp_path)
    Path("aquarium.pug").write_text(AQUARIUM)
    Path("hard.pug").write_text(HEAT_HARD)
    told = "only balance that drift"
    r = CliRunner().invoke(main, ["learn", "aquarium.pug", "-o", "learned.pug"])
    assert r.exit_code == 1 and told in r.output
    assert "(warm ^id T1) held at 0.833 < 0.99" in r.output and "lower it by 0.00833 a cycle" in r.output
    r = CliRunner().invoke(main, ["run", "aquarium.pug", "--kb", "hard.pug", "--no-learn"])
    assert r.exit_code == 0 and told not in r.output
    r = CliRunner().invoke(main, ["run", "aquarium.pug", "--kb", "learned.pug", "--no-learn", "--max-cycles", "40"])
    assert r.exit_code == 1 and told not in r.output  # still rising
    Path("dry.pug").write_text(AQUARIUM.replace("(* -0.01 (- ?c 18.0))", "0.0").replace("0.4 ?p", "0.0004 ?p"))
    r = CliRunner().invoke(main, ["learn", "dry.pug"])
    assert r.exit_code == 1 and told not in r.output  # too weak, but nothing pulls back


# A kiln held in a band round 9 while it loses heat; the burner's gas flows only as far
# as a valve a crank opens (a gate at 0 at the start).
KILN = """
(control burner ^flame :max 1.0)
(control valve ^crank :max 1.0)
(concept (fired ^id ?k)
  :elements ((kiln ^id ?k ^heat ?h))
  :veracity (max 0.0 (- 1.0 (/ (abs (- ?h 9.0)) 4.0))))
(process (cooling ?k)
  :elements ((kiln ^id ?k ^heat ?h))
  :changes ((kiln ^id ?k ^heat (* -0.01 ?h))))
(process (burning ?b ?k)
  :elements ((burner ^id ?b ^flame ?u ^kiln ?k ^valve ?v) (valve ^id ?v ^open ?o) (kiln ^id ?k ^heat ?h))
  :changes ((kiln ^id ?k ^heat (* 3.0 ?o ?u))))
(process (cranking ?v)
  :elements ((valve ^id ?v ^crank ?c ^open ?o))
  :changes ((valve ^id ?v ^open (max (- 0.0 ?o) (min (- 1.0 ?o) (* 0.1 ?c))))))
(motive (fired ^id ?k) :function 1.0 :type achievement)
(scenario firing
  :world process
  :entities ((burner ^id B1 ^kiln K1 ^valve V1) (valve ^id V1 ^open 0.0) (kiln ^id K1 ^heat 2.0))
  :goals ((fired ^id K1))
  :max-cycles 400)
"""


def test_a_drift_balance_that_jitters_in_a_band_is_told_too(tmp_path, monkeypatch):
    """The kiln's flame skill stops and restarts every few cycles at the balance, so its
    goal jitters between about 0.95 and 0.97 and never holds one value: it is told all the
    same, with the band; with a threshold inside the band the goal is reached and
    nothing is told."""
    monkeypatch.chdir(tmp_path)
    Path("kiln.pug").write_text(KILN)
    r = CliRunner().invoke(main, ["learn", "kiln.pug", "-o", "learned.pug"])
    assert r.exit_code == 1 and "only balance that drift" in r.output
    assert re.search(r"\(fired \^id K1\) held at 0\.97\d < 0\.99 \(jittering down to 0\.9[45]\d\)", r.output)
    Path("lower.pug").write_text(KILN.replace(":max-cycles 400)", ":max-cycles 400 :threshold 0.95)"))
    r = CliRunner().invoke(main, ["learn", "lower.pug", "-o", "lower-learned.pug"])
    assert r.exit_code == 0 and "only balance that drift" not in r.output
