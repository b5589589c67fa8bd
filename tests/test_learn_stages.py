"""Issue 9, case 10: each stage of the learner (pug/learn/) on its own, on small domains
written here, plus the writing of learned files (case 9)."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from pug.beliefs import Inference
from pug.cli import main
from pug.expr import FunctionLibrary, compile_expr
from pug.learn import Learner
from pug.learn.analyse import choose, gains, maximise, prepare
from pug.learn.build import build, skill_name
from pug.learn.retrieve import applicable, retrieve
from pug.learn.target import LearningFailure, analyse_target
from pug.session import bundled
from pug.state import Goal
from pug.syntax import ast
from pug.syntax.loader import load

SCENARIOS = bundled("scenarios")

# A heater that warms the room its ^room names; a second heater on another room.
HEATERS = """
(control heater ^power :max 1.0)
(concept (room-warm ^id ?r)
  :elements ((room ^id ?r ^temperature ?c))
  :veracity (cond ((>= ?c 20.0) 1.0) ((<= ?c 10.0) 0.0) (t (/ (- ?c 10.0) 10.0))))
(process (heating ?h ?r)
  :elements ({heater} {room})
  :changes ((room ^id ?r ^temperature (* 1.5 ?p))))
"""
HEATER = "(heater ^id ?h ^power ?p ^room ?r)"
ROOM = "(room ^id ?r ^temperature ?c)"
HEATER_STATE = {
    "heater": [{"id": "H1", "room": "K2", "power": 0.0}, {"id": "H2", "room": "K1", "power": 0.0}],
    "room": [{"id": "K2", "temperature": 12.0}, {"id": "K1", "temperature": 11.0}],
}

# A lawn watered through a valve that starts shut: the pump's effect is gated.
SPRINKLER = """
(control pump ^flow :max 1.0)
(control valve ^crank :max 1.0)
(concept (lawn-wet ^id ?g)
  :elements ((lawn ^id ?g ^moisture ?w))
  :veracity (cond ((>= ?w 10.0) 1.0) ((<= ?w 0.0) 0.0) (t (/ ?w 10.0))))
(process (watering ?p ?v ?g)
  :elements ((pump ^id ?p ^flow ?f) (valve ^id ?v ^opening ?o) (lawn ^id ?g ^moisture ?w))
  :changes ((lawn ^id ?g ^moisture (* 2.0 ?f ?o))))
(process (cranking ?v)
  :elements ((valve ^id ?v ^crank ?k ^opening ?o))
  :changes ((valve ^id ?v ^opening (* 0.2 ?k (- 1.0 ?o)))))
"""
SPRINKLER_STATE = {
    "pump": [{"id": "P1", "flow": 0.0}],
    "valve": [{"id": "V1", "opening": 0.0, "crank": 0.0}],
    "lawn": [{"id": "G1", "moisture": 0.0}],
}


def kb_of(tmp_path: Path, text: str, name: str = "k.pug"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return load([path])


def state_of(kb, percepts):
    return Inference(kb).infer(percepts)


def pipeline(kb, goal: Goal, percepts):
    """Stages 1 and 2 and the bindings in the state, as the learner runs them."""
    target = analyse_target(kb, goal)
    ids = goal.id if isinstance(goal.id, tuple) else (goal.id,)
    env0 = dict(zip(target.head_ids, ids, strict=True))
    here = applicable(retrieve(kb, target, goal.text()), target, env0, state_of(kb, percepts), set(kb.concepts))
    assert here is not None
    retrieval, env = here
    return target, retrieval, env


# ---------------------------------------------------------------- 1. target analysis


def test_target_core_is_a_named_function_and_negation_flips_it(tmp_path):
    kb = kb_of(tmp_path, HEATERS.format(heater=HEATER, room=ROOM))
    t = analyse_target(kb, Goal("room-warm", "K1"))
    assert [f.name for f in t.functions] == ["*room-warm", "*room-warm-v"]
    assert t.core == ast.Call("*room-warm", (ast.Var("c"),))
    assert t.reads == (("c", 0, "temperature"),)
    n = analyse_target(kb, Goal("room-warm", "K1", negated=True))
    assert n.core == ast.Call("-", (ast.Num(1.0), t.core))


def test_target_without_veracity_fails_clearly(tmp_path):
    kb = kb_of(
        tmp_path,
        "(concept (ready ^id ?k) :conditions ((warm ^id ?k)))\n(concept (warm ^id ?k) :elements ((kettle ^id ?k ^t ?c)) :veracity ?c)\n",
    )
    with pytest.raises(LearningFailure, match="has no :veracity"):
        analyse_target(kb, Goal("ready", "K1"))


# ---------------------------------------------------------------- 2. process retrieval


@pytest.mark.parametrize("order", list(itertools.permutations([HEATER, ROOM])))
def test_links_are_kept_whatever_the_order_of_elements(tmp_path, order):
    """case 5: the heater is tied to the goal's room by its ^room link, in either order."""
    kb = kb_of(tmp_path, HEATERS.format(heater=order[0], room=order[1]))
    target, retrieval, env = pipeline(kb, Goal("room-warm", "K1"), HEATER_STATE)
    [heater] = [p for p in retrieval.elements if p.type == "heater"]
    assert heater.get("room") == ast.Var("r")
    assert env[heater.get("id").name] == "H2"  # the heater wired to K1, not the first listed
    [control] = retrieval.controls()
    assert (control.entity_type, control.attr) == ("heater", "power")


def test_two_entities_of_one_type_keep_their_own_controls(tmp_path):
    """case 5: a striker pushes a puck toward a mark; all three are discs."""
    kb = kb_of(
        tmp_path,
        """
(control disc ^push :max 1.0)
(concept (at ^id (?p ?m))
  :elements ((disc ^id ?p ^x ?x) (disc ^id ?m ^x ?g))
  :veracity (cond ((>= (abs (- ?g ?x)) 5.0) 0.0) (t (- 1.0 (/ (abs (- ?g ?x)) 5.0)))))
(process (strike ?s ?p)
  :elements ((disc ^id ?s ^push ?f ^touching ?p) (disc ^id ?p ^x ?x))
  :changes ((disc ^id ?p ^x (* 0.1 ?f))))
""",
    )
    percepts = {
        "disc": [
            {"id": "S", "x": 0.0, "push": 0.0, "touching": "P"},
            {"id": "P", "x": 1.0, "push": 0.0, "touching": "none"},
            {"id": "M", "x": 4.0, "push": 0.0, "touching": "none"},
        ]
    }
    target, retrieval, env = pipeline(kb, Goal("at", ("P", "M")), percepts)
    [control] = retrieval.controls()
    assert env[control.entity_var] == "S"  # the striker's push, not the puck's or the mark's
    choice = choose(prepare(kb, target, retrieval, env), control, set())
    assert choice.gains.sign == 1.0 and choice.helps_now


# ---------------------------------------------------------------- 3. control analysis


def test_a_gated_control_is_learned_with_affordance_zero_now(tmp_path):
    """case 1: the valve is shut, so pumping does nothing now; the expressions show it
    helps once the valve opens (the cranking process stops at opening 1)."""
    kb = kb_of(tmp_path, SPRINKLER)
    target, retrieval, env = pipeline(kb, Goal("lawn-wet", "G1"), SPRINKLER_STATE)
    box = prepare(kb, target, retrieval, env).box
    [opening] = [p.get("opening").name for p in retrieval.elements if p.type == "valve"]
    assert box[opening] == (0.0, 1.0)  # from 0 now to cranking's fixed point
    [control] = retrieval.controls()
    choice = choose(prepare(kb, target, retrieval, env), control, set())
    assert choice.gains.sign == 1.0 and not choice.helps_now
    assert choice.umax == pytest.approx(0.2)  # 2 x 1 x 1 of moisture over 10: the largest step


def test_a_change_of_variables_gives_the_same_gate(tmp_path):
    """case 1: the gate written as 1 - slip instead of an opening."""
    kb = kb_of(
        tmp_path,
        SPRINKLER.replace("(* 2.0 ?f ?o)", "(* 2.0 ?f (- 1.0 ?o))").replace("(* 0.2 ?k (- 1.0 ?o))", "(* -0.2 ?k ?o)"),
    )
    state = {**SPRINKLER_STATE, "valve": [{"id": "V1", "opening": 1.0, "crank": 0.0}]}
    target, retrieval, env = pipeline(kb, Goal("lawn-wet", "G1"), state)
    [control] = retrieval.controls()
    choice = choose(prepare(kb, target, retrieval, env), control, set())
    assert choice.gains.sign == 1.0 and not choice.helps_now and choice.umax == pytest.approx(0.2)


def test_umax_does_not_depend_on_where_learning_happens(tmp_path):
    """case 3: the left turn learned with the target 5 degrees off and 90 degrees off
    gets the same bound (it used to be ten times smaller at 5 degrees)."""
    kb = load([bundled("kb/rover.pug")])
    learner = Learner(kb)
    move = Goal("robot-at", ("R1", "O1"))
    facing = {
        "robot": [{"id": "R1", "radius": 0.15, "fuel": 50.0, "move-rate": 0.0, "turn-rate": 0.0}],
        "object": [{"id": "O1", "type": "target", "radius": 0.4, "distance": 3.0, "angle": 0.0}],
    }
    learner.learn(move, state_of(kb, facing), frozenset(), "task-planning", 0)
    [affords] = [c for c in kb.concepts if c.startswith("affords-move")]
    bounds = []
    for angle in (-5.0, -90.0):
        at = {**facing, "object": [{**facing["object"][0], "angle": angle}]}
        goal = Goal(affords, ("R1", "O1"))
        target, retrieval, env = pipeline(kb, goal, at)
        turn = next(c for c in retrieval.controls() if c.attr == "turn-rate")
        choice = choose(prepare(kb, target, retrieval, env), turn, set())
        assert choice.gains.sign == -1.0  # the object is on the left
        bounds.append(choice.umax)
    assert bounds[0] == pytest.approx(bounds[1], rel=1e-3)


def test_signs_come_from_the_state_and_one_never_blocks_the_other(tmp_path):
    """case 2: a rudder; the helpful sign depends on which side the course lies."""
    kb = kb_of(
        tmp_path,
        """
(control boat ^rudder :max 2.0)
(concept (on-course ^id ?b)
  :elements ((boat ^id ?b ^heading ?h ^course ?k))
  :veracity (cond ((>= (abs (- ?h ?k)) 90.0) 0.0) (t (- 1.0 (/ (abs (- ?h ?k)) 90.0)))))
(process (steer ?b)
  :elements ((boat ^id ?b ^rudder ?u ^heading ?h))
  :changes ((boat ^id ?b ^heading ?u)))
""",
    )
    learner = Learner(kb)
    goal = Goal("on-course", "B1")
    signs = []
    for heading in (10.0, -10.0):
        percepts = {"boat": [{"id": "B1", "heading": heading, "course": 0.0, "rudder": 0.0}]}
        assert learner.learn(goal, state_of(kb, percepts), frozenset(), "task-planning", 0)
        signs.append(kb.learned[-1].control[0].slots[1].value.name)
    assert signs == ["-", "+"]


def test_maximise_finds_an_interior_peak():
    fn = compile_expr(
        ast.Call("-", (ast.Num(0.0), ast.Call("*", (ast.Call("-", (ast.Var("x"), ast.Num(3.3))),) * 2))),
        FunctionLibrary({}),
    )
    assert maximise(fn, {"x": (-50.0, 50.0)}, {"x": 0.0}) == pytest.approx(0.0, abs=1e-9)


DOMAINS = Path(__file__).parent / "domains"


def _fridge(temperature: float):
    return {
        "compressor": [{"id": "C1", "in": "F1", "power": 0.0}],
        "strip": [{"id": "S1", "in": "F1", "power": 0.0}],
        "fridge": [{"id": "F1", "temperature": temperature, "coil": -10.0, "want": 4.0}],
    }


@pytest.mark.parametrize(
    ("temperature", "root", "refused"), [(9.0, "compressor", "strip"), (1.0, "strip", "compressor")]
)
def test_a_support_that_lowers_the_goal_it_serves_is_refused(temperature, root, refused):
    """Warming a fridge makes its compressor pump heat faster, cooling it makes the
    heater strip's step fit the set-point better: each raises the other's affordance,
    and each lowers the set-point goal the other works for. Neither is learned as a
    support, and the story says why."""
    kb = load([DOMAINS / "fridge.pug"])
    learner = Learner(kb)
    state = state_of(kb, _fridge(temperature))
    assert learner.learn(Goal("at-set-point", "F1"), state, frozenset(), "task-planning", 0)
    [skill] = [f for f in kb.learned if isinstance(f, ast.Skill)]
    assert skill.control[0].type == root
    entity = "C1" if root == "compressor" else "S1"
    affords = Goal(skill.conditions[0].type, ("F1", entity))
    assert not learner.learn(affords, state, frozenset({(entity, "power")}), "task-planning", 0)
    [why] = learner.failures
    assert f"{refused} ^power: + would raise it, but it lowers (at-set-point ^id F1)" in why


def test_a_support_that_does_not_touch_the_goal_is_kept():
    """The turn that makes moving work serves robot-at, which turning does not change:
    it is learned as before (paper §5.3)."""
    kb = load([bundled("kb/rover.pug")])
    learner = Learner(kb)
    percepts = {
        "robot": [{"id": "R1", "radius": 0.15, "fuel": 50.0, "move-rate": 0.0, "turn-rate": 0.0}],
        "object": [{"id": "O1", "type": "target", "radius": 0.4, "distance": 3.0, "angle": 90.0}],
    }
    state = state_of(kb, percepts)
    assert learner.learn(Goal("robot-at", ("R1", "O1")), state, frozenset(), "task-planning", 0)
    affords = Goal("affords-move-plus-to-robot-at", ("R1", "O1"))
    assert learner.learn(affords, state, frozenset({("R1", "move-rate")}), "task-planning", 0)
    assert kb.learned[-1].name == "turn-plus-for-move-plus" and not learner.failures


def test_too_cold_the_greenhouse_learns_the_heater():
    """At 15.5 with the ideal 25 the comfort is clipped at 0 inside *comfort; read
    through, heating helps now and venting (which only cools) does not, so only the
    heater is learned (it used to learn the vent alone, and nothing ran)."""
    kb = load([DOMAINS / "greenhouse.pug"])
    percepts = {
        "vent": [{"id": "V1", "of": "G1", "open": 0.0}],
        "heater": [{"id": "H1", "of": "G1", "power": 0.0}],
        "greenhouse": [{"id": "G1", "temperature": 15.5, "outside": 2.0, "ideal": 25.0}],
    }
    assert Learner(kb).learn(Goal("comfortable-plants", "G1"), state_of(kb, percepts), frozenset(), "t", 0)
    assert [f.control[0].type for f in kb.learned if isinstance(f, ast.Skill)] == ["heater"]


def test_just_above_its_mark_a_cistern_learns_the_drain():
    """The level may rise to the header's 11.2 (where feeding stops), so the range
    reaches where a full drain step helps; and here, 0.12 above the mark, the executed
    step helps although a full one overshoots. Only the drain is learned."""
    kb = load([DOMAINS / "cistern.pug"])
    percepts = {
        "header": [{"id": "H1", "level": 11.2}],
        "feed": [{"id": "V1", "from": "H1", "to": "T1", "open": 0.0}],
        "drain": [{"id": "D1", "of": "T1", "open": 0.0}],
        "cistern": [{"id": "T1", "level": 6.1, "mark": 5.98}],
    }
    target, retrieval, env = pipeline(kb, Goal("at-mark", "T1"), percepts)
    analysis = prepare(kb, target, retrieval, env)
    assert analysis.box["l"] == pytest.approx((0.0, 11.2))
    [drain] = [c for c in retrieval.controls() if c.entity_type == "drain"]
    choice = choose(analysis, drain, set())
    assert choice.gains.sign == 1.0 and choice.helps_now


@pytest.mark.parametrize("water", [0.0, 5.0, 9.5])
def test_a_gain_that_is_all_drift_learns_no_skill(water):
    """rainfeed.pug: the rain fills the tank whatever the bilge pump does, and run
    backward, (max 0 ?u), the pump does nothing. Its executed step's gain is the rain's
    alone, so neither sign is learned for it, with the feeder known or not; the
    feeder, whose own step adds to the rain's, is."""
    kb = load([DOMAINS / "rainfeed.pug"])
    percepts = {
        "feeder": [{"id": "F1", "tank": "T1", "feed": 0.0}],
        "bilge": [{"id": "B1", "tank": "T1", "drain": 0.0}],
        "tank": [{"id": "T1", "water": water}],
    }
    target, retrieval, env = pipeline(kb, Goal("tank-full", "T1"), percepts)
    analysis = prepare(kb, target, retrieval, env)
    [feed] = [c for c in retrieval.controls() if c.attr == "feed"]
    [drain] = [c for c in retrieval.controls() if c.attr == "drain"]
    for known in (set(), {1.0}, {-1.0}):
        assert choose(analysis, drain, known) == "neither sign raises it anywhere in the reachable range"
    choice = choose(analysis, feed, set())
    assert choice.gains.sign == 1.0 and choice.helps_now


BOLT = (DOMAINS / "bolt.pug").read_text(encoding="utf-8")


@pytest.mark.parametrize("scale", [1.0, 1000.0])
def test_the_reach_of_a_freely_driven_attribute_follows_its_units(tmp_path, scale):
    """case 3: the bolt's ^drawn written in thousandths (the clamp at 1000, the draw
    200 a cycle) gives the push the same bound: how far a control can push what it
    drives freely comes from its rate, not from a number in the attribute's units."""
    text = BOLT.replace("(* 8.0 ?f (clamp ?b 0.0 1.0))", f"(* {8.0 / scale} ?f (clamp ?b 0.0 {scale}))")
    kb = kb_of(tmp_path, text.replace("(* 0.2 ?w)", f"(* {0.2 * scale} ?w)"))
    percepts = {"person": [{"id": "A1", "push": 0.0, "draw": 0.0}], "door": [{"id": "D1", "angle": 0.0, "drawn": 0.0}]}
    target, retrieval, env = pipeline(kb, Goal("door-open", "D1"), percepts)
    [push] = [c for c in retrieval.controls() if c.attr == "push"]
    choice = choose(prepare(kb, target, retrieval, env), push, set())
    assert choice.gains.sign == 1.0 and not choice.helps_now
    assert choice.umax == pytest.approx(0.1)  # 8 degrees of 80 with the bolt drawn


def test_the_core_reads_through_a_users_function(tmp_path):
    """A clip written inside a function is still a clip: the greenhouse's comfort is
    (max 0 (- 1 (/ (abs (- ?c ?want)) 6))) in *comfort, and its core keeps grading
    far from the ideal, so heating counts as progress from 10 degrees off."""
    kb = load([DOMAINS / "greenhouse.pug"])
    target = analyse_target(kb, Goal("comfortable-plants", "G1"))
    library = FunctionLibrary({**kb.functions, **{f.name: f for f in target.functions}})
    core = compile_expr(target.core, library)
    assert core({"c": 15.0, "i": 25.0}) == pytest.approx(1.0 - 10.0 / 6.0)


def test_the_range_is_computed_once_per_learner_call(monkeypatch):
    """Two controls, one reachable range (and one function library) for both."""
    import pug.learn.analyse as analyse

    calls = []
    real = analyse.ranges
    monkeypatch.setattr(analyse, "ranges", lambda *a: calls.append(1) or real(*a))
    kb = load([DOMAINS / "fridge.pug"])
    Learner(kb).learn(Goal("at-set-point", "F1"), state_of(kb, _fridge(9.0)), frozenset(), "task-planning", 0)
    assert len(calls) == 1


# ---------------------------------------------------------------- 4-5. skill and affordance


def test_fresh_names_never_capture_the_users_variables(tmp_path):
    """case 9: the target already uses ?now, ?next and ?gain."""
    kb = kb_of(
        tmp_path,
        """
(control tap ^flow :max 1.0)
(concept (full ^id ?t)
  :elements ((tub ^id ?t ^level ?now ^next ?next ^gain ?gain))
  :binds ((?u (/ ?now 10.0)))
  :veracity (cond ((>= ?u 1.0) 1.0) ((<= ?u 0.0) 0.0) (t ?u)))
(process (fill ?p ?t)
  :elements ((tap ^id ?p ^flow ?f) (tub ^id ?t ^level ?now))
  :changes ((tub ^id ?t ^level (* 1.0 ?f))))
""",
    )
    percepts = {"tap": [{"id": "P", "flow": 0.0}], "tub": [{"id": "T", "level": 2.0, "next": 0.0, "gain": 0.0}]}
    target, retrieval, env = pipeline(kb, Goal("full", "T"), percepts)
    [control] = retrieval.controls()
    choice = choose(prepare(kb, target, retrieval, env), control, set())
    skill, concept = build(target, retrieval, choice, skill_name(choice, target, set()), "affords-x")
    names = [b.var for b in concept.binds]
    assert names == ["now2", "next2", "full", "gain2", "best"]
    assert skill.name == "flow-plus-to-full"


def test_the_skill_keeps_the_link_to_its_room(tmp_path):
    kb = kb_of(tmp_path, HEATERS.format(heater=HEATER, room=ROOM))
    target, retrieval, env = pipeline(kb, Goal("room-warm", "K1"), HEATER_STATE)
    [control] = retrieval.controls()
    choice = choose(prepare(kb, target, retrieval, env), control, set())
    skill, concept = build(target, retrieval, choice, "power-plus-to-room-warm", "affords-power-plus-to-room-warm")
    for form in (skill, concept):
        [heater] = [p for p in form.elements if p.type == "heater"]
        assert heater.get("room") == ast.Var("r")


def test_gains_use_the_executed_step(tmp_path):
    """case 4: ?next reads the target's veracity (the step S x M x (1 - V))."""
    kb = kb_of(tmp_path, HEATERS.format(heater=HEATER, room=ROOM))
    target, retrieval, env = pipeline(kb, Goal("room-warm", "K1"), HEATER_STATE)
    g = gains(target, retrieval, retrieval.controls()[0], 1.0)
    from pug.expr import calls

    assert "*room-warm-v" in calls(g.exec_next) and "*room-warm-v" not in calls(g.full_next)


# ---------------------------------------------------------------- writing learned files (case 9)


def test_stdout_holds_only_pug_text(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(main, ["learn", str(SCENARIOS / "approach.pug")])
    assert r.exit_code == 0
    assert "cycle    0" not in r.stdout and "cycle    0  learned skill" in r.stderr
    Path("out.pug").write_text(r.stdout)
    assert CliRunner().invoke(main, ["check", "out.pug"]).exit_code == 0  # includes resolve from the cwd


def test_output_that_is_also_a_kb_is_merged(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    assert runner.invoke(main, ["learn", str(SCENARIOS / "turn-and-approach.pug"), "-o", "L.pug", "-q"]).exit_code == 0
    left = tmp_path / "left.pug"
    left.write_text(
        (SCENARIOS / "turn-and-approach.pug")
        .read_text()
        .replace("../kb/rover.pug", str(bundled("kb/rover.pug")))
        .replace("^heading 90.0", "^heading -90.0")
    )
    r = runner.invoke(main, ["learn", str(left), "--kb", "L.pug", "-o", "L.pug", "-q", "--trace", "t.jsonl"])
    assert r.exit_code == 0, r.output
    text = Path("L.pug").read_text()
    new = [
        json.loads(x)["name"] for x in Path("t.jsonl").read_text().splitlines() if json.loads(x)["type"] == "learned"
    ]
    assert new and all(f"({'skill' if not n.startswith('affords') else 'concept'} ({n}" in text for n in new)
    assert text.count("(skill ") == 3  # the two it held and the new left turn
    assert runner.invoke(main, ["check", "L.pug"]).exit_code == 0


def test_a_one_file_domain_is_included_so_the_learned_file_checks_alone(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    domain = tmp_path / "lawn.pug"
    domain.write_text(
        SPRINKLER
        + """
(scenario water :world process
  :entities ((pump ^id P1) (valve ^id V1 ^opening 0.0) (lawn ^id G1 ^moisture 0.0))
  :goals ((lawn-wet ^id G1)) :max-cycles 200)
"""
    )
    runner = CliRunner()
    r = runner.invoke(main, ["learn", str(domain), "-o", "out/L.pug", "-q"]) if Path("out").mkdir() is None else None
    assert r.exit_code == 0, r.output
    assert '(include "../lawn.pug")' in Path("out/L.pug").read_text()
    assert runner.invoke(main, ["check", "out/L.pug"]).exit_code == 0
    r = runner.invoke(main, ["run", str(domain), "--kb", "out/L.pug", "--no-learn", "-q"])
    assert r.exit_code == 0


# ---------------------------------------------------------------- unseen shapes (probe)


@pytest.mark.parametrize(("gate", "shut"), [("?r", 0.0), ("(- 1.0 ?r)", 1.0)])
def test_a_gate_behind_a_gate_still_reaches_its_stop(tmp_path, gate, shut):
    """case 1, two levels: the valve opens only as far as a latch is released (or, as
    a change of variables, as far as a lock is not engaged), and that inner gate is
    shut now; cranking still stops the opening at 1 whatever it, so the pump's range
    keeps the open valve and the pump is learned (affordance 0 now)."""
    kb = kb_of(
        tmp_path,
        SPRINKLER.replace(
            "(valve ^id ?v ^crank ?k ^opening ?o))", "(valve ^id ?v ^crank ?k ^opening ?o ^released ?r))"
        ).replace("(* 0.2 ?k (- 1.0 ?o))", f"(* 0.2 ?k {gate} (- 1.0 ?o))"),
    )
    state = {**SPRINKLER_STATE, "valve": [{"id": "V1", "opening": 0.0, "crank": 0.0, "released": shut}]}
    target, retrieval, env = pipeline(kb, Goal("lawn-wet", "G1"), state)
    analysis = prepare(kb, target, retrieval, env)
    [opening] = [p.get("opening").name for p in retrieval.elements if p.type == "valve"]
    assert analysis.box[opening] == (0.0, 1.0)
    [control] = retrieval.controls()
    choice = choose(analysis, control, set())
    assert choice.gains.sign == 1.0 and not choice.helps_now


BAND = "(cond ((<= ?c 33.0) 0.0) ((< ?c 37.0) (/ (- ?c 33.0) 4.0)) ((<= ?c 38.0) 1.0) ((< ?c 42.0) (/ (- 42.0 ?c) 4.0)) (t 0.0))"


@pytest.mark.parametrize(("temperature", "sign"), [(27.0, 1.0), (34.0, 1.0), (41.0, -1.0), (47.0, -1.0)])
def test_a_band_graded_in_two_pieces_gives_the_sign_of_its_side(tmp_path, temperature, sign):
    """case 4: a set-point band written as a cond with a rising and a falling piece; the
    core keeps both pieces (and carries the floors on), so too cold learns + and too hot
    learns -, also deep in the flat tails where the veracity is 0."""
    kb = kb_of(
        tmp_path,
        HEATERS.format(heater=HEATER, room=ROOM).replace(
            "(cond ((>= ?c 20.0) 1.0) ((<= ?c 10.0) 0.0) (t (/ (- ?c 10.0) 10.0)))", BAND
        ),
    )
    state = {**HEATER_STATE, "room": [{"id": "K2", "temperature": 12.0}, {"id": "K1", "temperature": temperature}]}
    target, retrieval, env = pipeline(kb, Goal("room-warm", "K1"), state)
    analysis = prepare(kb, target, retrieval, env)
    [control] = retrieval.controls()
    choice = choose(analysis, control, set())
    assert not isinstance(choice, str), choice
    assert choice.gains.sign == sign and choice.helps_now


def test_a_process_condition_keeps_the_link_to_its_entity(tmp_path):
    """case 6 with case 5: the heater warms only while the supply its ^mains names is
    on; the affordance tests that supply (the link stays), not any supply."""
    kb = kb_of(
        tmp_path,
        HEATERS.format(heater="(heater ^id ?h ^power ?p ^room ?r ^mains ?m)", room=ROOM).replace(
            "  :changes ((room", "  :conditions ((mains ^id ?m ^state on))\n  :changes ((room"
        )
        + "(scenario s :world process :entities ((mains ^id N1 ^state on) (heater ^id H1 ^room K1 ^mains N1)"
        " (room ^id K1 ^temperature 11.0)) :goals ((room-warm ^id K1)))",
    )
    state = {
        "mains": [{"id": "N1", "state": "on"}],
        "heater": [{"id": "H1", "room": "K1", "mains": "N1", "power": 0.0}],
        "room": [{"id": "K1", "temperature": 11.0}],
    }
    target, retrieval, env = pipeline(kb, Goal("room-warm", "K1"), state)
    [control] = retrieval.controls()
    choice = choose(prepare(kb, target, retrieval, env), control, set())
    _skill, concept = build(target, retrieval, choice, "s", "affords-s")
    [heater] = [p for p in concept.elements if p.type == "heater"]
    [cond] = concept.conditions
    assert heater.get("mains") == cond.get("id")


def test_a_stop_is_common_only_when_no_other_attribute_moves_it():
    from pug.learn.analyse import _common_root
    from pug.syntax import ast

    def call(op, *args):
        return ast.Call(op, args)

    o, r, a, b, x = (ast.Var(n) for n in "orabx")
    library = FunctionLibrary({})
    # a hatch swings open as far as its latch is released: it stops at 1 whatever ?r
    hatch = call("*", ast.Num(0.25), r, call("-", ast.Num(1.0), o))
    assert _common_root(hatch, "o", library) == 1.0
    # the root ?a / ?b moves with both (it is 1 only where they are equal)
    ratio = call("*", b, call("-", a, call("*", b, x)))
    assert _common_root(ratio, "x", library) is None


# ---------------------------------------------------------------- unseen shapes (probe, this round)

ALARM = """
(control alarm ^key :max 1.0)
(concept (armed ^id ?a)
  :elements ((alarm ^id ?a ^arming ?k))
  :veracity (cond ((>= ?k 0.5) 1.0) ((<= ?k 0.0) 0.0) (t (/ ?k 0.5))))
(concept (sensor-live ^id ?s)
  :elements ((sensor ^id ?s ^power ?p))
  :veracity (cond ((> ?p 0.5) 1.0) (t 0.0)))
(concept (alarmed ^id (?a ?s))
  :elements ((alarm ^id ?a) (sensor ^id ?s))
  :conditions ((armed ^id ?a) (sensor-live ^id ?s)))
(process (keying ?a)
  :elements ((alarm ^id ?a ^key ?k ^arming ?m))
  :changes ((alarm ^id ?a ^arming (* 0.2 ?k))))
"""


@pytest.mark.parametrize("arming", [1.0, 0.4])
def test_a_negated_conjunction_is_graded_by_each_condition(tmp_path, arming):
    """case 6: (not C) for a C that is only its :conditions holds once one condition
    fails. Its core sums each condition's distance from holding, so turning the key
    back counts as progress even while the arming is above 0.5 (armed fully true) and
    the sensor simply live; the learned sign is the key's -. Before, such a goal was
    refused: "concept 'alarmed' has no :veracity to analyse" (tests/domains/vault.pug)."""
    kb = kb_of(tmp_path, ALARM)
    goal = Goal("alarmed", ("A1", "S1"), negated=True)
    state = {"alarm": [{"id": "A1", "arming": arming, "key": 0.0}], "sensor": [{"id": "S1", "power": 1.0}]}
    target, retrieval, env = pipeline(kb, goal, state)
    assert {attr for _v, _i, attr in target.reads} == {"arming", "power"}
    analysis = prepare(kb, target, retrieval, env)
    [control] = retrieval.controls()
    choice = choose(analysis, control, set())
    assert not isinstance(choice, str), choice
    assert choice.gains.sign == -1.0 and choice.helps_now
    # the veracity the executed step reads is the negation's: 1 - the least condition
    v = compile_expr(target.veracity, analysis.library)
    assert v(env) == pytest.approx(1.0 - min(1.0, arming / 0.5))


def test_a_gate_shut_over_an_interval_is_graded_in_the_affordance_it_makes(tmp_path):
    """case 1: a press moves only with the pressure above 2 bar, (max 0 (- ?p 2)), and
    the accumulator is at 0. The press's affordance, as the pump's target, is 0 over
    the whole of [0, 2]: its core with the gate's floor taken off (`open_floors`) still
    shows each stroke of the pump bringing the opening nearer, so the pump skill helps
    now and the run goes on (tests/domains/threshold.pug was stuck at cycle 24)."""
    from pug.learn.target import open_floors

    gate = ast.Call("max", (ast.Num(0.0), ast.Call("-", (ast.Var("p"), ast.Num(2.0)))))
    ceiling = ast.Call("min", (ast.Num(1.0), ast.Var("o")))
    assert open_floors(ast.Call("*", (ast.Var("v"), gate, ceiling))) == ast.Call(
        "*", (ast.Var("v"), ast.Call("-", (ast.Var("p"), ast.Num(2.0))), ceiling)
    )
    # a function that is itself a floor is read through; a [0, 1] clip and a guard are not
    above = ast.Function(
        "*above", ("x", "y"), ast.Call("max", (ast.Num(0.0), ast.Call("-", (ast.Var("x"), ast.Var("y")))))
    )
    clip = ast.Function("*v", ("x",), ast.Call("max", (ast.Num(0.0), ast.Call("min", (ast.Num(1.0), ast.Var("x"))))))
    guard = ast.Function("*r", ("x",), ast.Call("sqrt", (gate,)))
    fns = {f.name: f for f in (above, clip, guard)}
    for call, opened in [
        (ast.Call("*above", (ast.Var("p"), ast.Num(2.0))), ast.Call("-", (ast.Var("p"), ast.Num(2.0)))),
        (ast.Call("*v", (ast.Var("p"),)), ast.Call("*v", (ast.Var("p"),))),
        (ast.Call("*r", (ast.Var("p"),)), ast.Call("*r", (ast.Var("p"),))),
    ]:
        assert open_floors(call, fns) == opened
    for name in ("threshold", "threshold-fn"):
        domain = Path(__file__).parent / "domains" / f"{name}.pug"
        r = CliRunner().invoke(main, ["learn", str(domain), "-o", str(tmp_path / f"{name}.pug")])
        assert r.exit_code == 0, r.output
        assert "start (pump-plus-for-valve-plus L1 A1)" in r.output


def test_a_balance_against_drift_has_a_floor_from_its_bound(tmp_path):
    """The spring (tests/domains/spring.pug): where drift changes what the control
    changes, the executed step can balance it, and near the balance its gain falls
    toward float noise while the affordance still grades the full step. There the gain
    must exceed the resolution of ?umax (six significant digits: half a unit of the
    sixth); where nothing balances the step (the tuner), 0 stays the floor."""
    from pug.learn.analyse import resolution

    assert resolution(0.6) == 5e-07 and resolution(0.0333333) == 5e-08 and resolution(125.0) == 5e-04
    out = {}
    for name in ("spring", "tuner"):
        path = tmp_path / f"{name}.pug"
        r = CliRunner().invoke(
            main, ["learn", str(Path(__file__).parent / "domains" / f"{name}.pug"), "-o", str(path), "-q"]
        )
        assert r.exit_code == 0, r.output
        out[name] = path.read_text()
    assert "(<= ?gain 5e-07) 0.0)" in out["spring"]  # the hold against the spring, ?umax 0.6
    assert "(<= ?gain 0.0) 0.0)" in out["spring"]  # the pump: no drift on the water
    assert "(<= ?gain 0.0) 0.0)" in out["tuner"] and "e-0" not in out["tuner"]


LOPSIDED = "(cond ((<= ?c 40.0) 0.0) ((<= ?c 80.0) (/ (- ?c 40.0) 40.0)) ((>= ?c 84.0) 0.0) (t (/ (- 84.0 ?c) 4.0)))"
TWO_SIDED = (
    "(cond ((and (>= ?c 12.0) (<= ?c 14.0)) 1.0) ((or (<= ?c 6.0) (>= ?c 20.0)) 0.0)"
    " ((< ?c 12.0) (/ (- ?c 6.0) 6.0)) (t (/ (- 20.0 ?c) 6.0)))"
)


@pytest.mark.parametrize(
    ("veracity", "at", "core"),
    [
        (LOPSIDED, 30.0, -0.25),
        (LOPSIDED, 86.0, -0.5),
        (TWO_SIDED, 3.0, -0.5),
        (TWO_SIDED, 23.0, -0.5),
        (TWO_SIDED, 16.0, 4 / 6),
    ],
)
def test_a_floor_carries_on_the_piece_it_meets(tmp_path, veracity, at, core):
    """case 4: a peak written with its pieces out of order (a scald above 84 listed
    before the falling side; tests/domains/greentea.pug) or a floor on both sides in one
    (or ...) clause (band-and.pug). Each floor carries on the piece that meets it where
    its test flips, so the core keeps falling past 84 and past 20; before, the floor
    above 84 took the rising piece (c - 40) / 40, and heating from 82.5 to 86 read as
    progress (the property test failed there)."""
    from pug.algebra import graded_core

    kb = kb_of(tmp_path, f"(concept (right ^id ?k) :elements ((kettle ^id ?k ^water ?c)) :veracity {veracity})")
    fn = compile_expr(graded_core(kb.concepts["right"].veracity), FunctionLibrary({}))
    assert fn({"c": at}) == pytest.approx(core)


def test_a_one_file_domain_learned_onto_itself_keeps_every_form(tmp_path, monkeypatch):
    """case 9: `pug learn D.pug -o D.pug` on a domain written as one file with its
    scenario: refused (the file is the user's) and left as it was; with --force, every
    form the user wrote is still there beside the learned ones, the file checks, and it
    runs to the goal with no learning."""
    monkeypatch.chdir(tmp_path)
    source = (Path(__file__).parent / "domains" / "lights.pug").read_text()
    Path("lights.pug").write_text(source)
    runner = CliRunner()
    r = runner.invoke(main, ["learn", "lights.pug", "-o", "lights.pug", "-q"])
    assert r.exit_code != 0 and Path("lights.pug").read_text() == source
    r = runner.invoke(main, ["learn", "lights.pug", "-o", "lights.pug", "-q", "--force"])
    assert r.exit_code == 0, r.output
    merged = load([Path("lights.pug")])
    original = tmp_path / "original.pug"
    original.write_text(source)
    before = load([original])
    assert set(before.concepts) < set(merged.concepts) and set(before.processes) == set(merged.processes)
    assert set(before.controls) == set(merged.controls) and len(before.motives) == len(merged.motives)
    assert merged.skills and set(before.scenarios) == set(merged.scenarios)
    assert runner.invoke(main, ["check", "lights.pug"]).exit_code == 0
    r = runner.invoke(main, ["run", "lights.pug", "--no-learn", "-q"])
    assert r.exit_code == 0, r.output


GATED_AFFORDANCE = """
(control tap ^flow :max 1.0)
(concept (full ^id ?b)
  :elements ((basin ^id ?b ^level ?l))
  :veracity (cond ((>= ?l 1.0) 1.0) ((<= ?l 0.0) 0.0) (t ?l)))
(concept (affords-flow-plus-to-full ^id ?b)
  :elements ((basin ^id ?b ^level ?l) (tap ^id ?t ^basin ?b ^open ?o))
  :binds ((?now ?l) (?next (+ ?l (* 0.1 ?o) -0.05)) (?full (+ ?l (* 0.2 ?o) -0.05))
          (?gain (- ?next ?now)) (?best (max ?gain (- ?full ?now))))
  :veracity (cond ((<= ?gain {floor}) 0.0) ((>= ?best 0.2) 1.0) (t (/ ?best 0.2))))
(skill (flow-plus-to-full ?b)
  :elements ((basin ^id ?b) (tap ^id ?t ^basin ?b))
  :conditions ((affords-flow-plus-to-full ^id ?b))
  :control ((tap ^id ?t ^flow +))
  :target (full ^id ?b))
"""


@pytest.mark.parametrize("floor", ["5e-07", "0.0"])
def test_an_affordance_target_whose_gain_can_sink_to_its_floor_keeps_that_clause(kb_text, floor):
    """A support's target is a learned affordance. Where drift can balance the served
    step (a floor above 0) its core keeps the first clause, graded below the floor, so
    a support never promises to raise an affordance whose executed gain sinks to 0
    while its full step (?best) still helps; with a floor of 0 (no drift to balance)
    the core is ?best / ?umax, as for the rover."""
    kb = kb_text(GATED_AFFORDANCE.format(floor=floor))
    target = analyse_target(kb, Goal("affords-flow-plus-to-full", "B1"))
    core = compile_expr(target.core, FunctionLibrary({**kb.functions, **{f.name: f for f in target.functions}}))
    # open 0.4: the executed step drains (gain -0.01), the full step fills (+0.03)
    env = {"l": 0.5, "o": 0.4}
    if floor == "0.0":
        assert core(env) == pytest.approx(0.03 / 0.2)
    else:
        assert core(env) == pytest.approx((-0.01 - 5e-07) / 0.2)
        assert core({"l": 0.5, "o": 0.6}) == pytest.approx(0.07 / 0.2)  # above the floor: ?best / S
        assert core({"l": 0.5, "o": 0.45}) < core({"l": 0.5, "o": 0.49}) < 0.0  # graded toward the floor


def test_a_negated_conjunction_grades_the_condition_that_decides_it():
    """(not (danger ...)), danger the conjunction of lit and leaking (tests/domains/
    gas-leak.pug): where the flame is within lit's graded range it alone decides the
    veracity, so the core moves with the flame and not with a leak still fully on;
    where both still fully hold (veracity 0) progress on either is progress."""
    kb = load([str(Path(__file__).parent / "domains" / "gas-leak.pug")])
    target = analyse_target(kb, Goal("danger", ("S1", "P1"), negated=True))
    library = FunctionLibrary({**kb.functions, **{f.name: f for f in target.functions}})
    core = compile_expr(target.core, library)
    veracity = compile_expr(target.veracity, library)
    at = {"f": 4.0, "g": 3.0}  # lit 0.75, leaking clipped at 1
    assert veracity(at) == pytest.approx(0.25)
    assert core({"f": 4.0, "g": 2.5}) == pytest.approx(core(at))  # the leak alone: no rise, as in the veracity
    assert core({"f": 3.6, "g": 3.0}) > core(at)
    both = {"f": 6.0, "g": 3.0}  # both fully hold: veracity 0
    assert veracity(both) == 0.0
    assert core({"f": 6.0, "g": 2.7}) > core(both) and core({"f": 5.6, "g": 3.0}) > core(both)
    assert core({"f": 4.9, "g": 3.0}) > core({"f": 5.1, "g": 3.0})  # entering the graded region rises
