"""§3.2's promise, as a property over every skill learned in the test domains
(tests/domains/, issue 9 "Must show"):

  * where a learned skill's affordance is > 0, executing that skill alone for one
    step — its control set by the rule S x M x (1 - V), every other control at 0, the
    kb's own processes as the dynamics (the `process` world) — raises the veracity of
    its target;
  * where the affordance is 0, that executed step does not raise it, and neither does
    a full step (S x M) when nothing else moves the target (a target that drifts by
    itself, a room leaking heat, may be raised by a full step a weaker one cannot beat).

The veracity judged is the target belief's, except for a target concept with
:conditions: there it is the concept's own :veracity, the node of §2.2's AND tree the
skill serves (its conditions are subgoals with skills of their own; docs/semantics.md,
"A target's :conditions"). The executed step is always the one the agent takes, with
the belief's veracity in S x M x (1 - V).

A chain's skill (control -> rate -> level, pug/learn/chain.py) promises progress at its
horizon, the level's rest point (§7 "deeper lookahead", docs/semantics.md): there the
judged quantity is its affordance's ``?now``, the target's core where the level comes
to rest if the rate is braked from this state, read before and after the world's step
(the world's processes, not the learned expression, make the step).

A skill whose :conditions test percepts (a learned `(not (pipe ^b ?t))`: the pipe
its affordance sums no term for is absent, docs/learning.md case 5) applies only
where they hold; elsewhere it is no candidate, so its intentions there are not judged.

States are drawn around each scenario's entities: a state of the learning run (its
start, or one on the way to the goal), then a walk of the kb's processes under random
control values held for a few steps at a time (so the walk goes somewhere rather than
dithering). Every state is one the domain can reach. Only targets strictly between 0 and 1 are judged (a clipped
veracity cannot show progress). Learning runs once per domain; a domain the learner
cannot learn yet fails its fixture and is xfail(strict=True), as in test_domains.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_domains import DOMAINS, LEARNER_GAPS

from pug.beliefs import CPattern, Inference, instantiate, match_conditions, match_elements
from pug.errors import PugError
from pug.expr import FunctionLibrary, compile_expr
from pug.learn import serving
from pug.session import make_session
from pug.state import StateProcessor, goal_of
from pug.syntax import ast
from pug.task import TaskPlanner
from pug.worlds.process import ProcessWorld

SEGMENTS = 6  # a walk holds up to this many control vectors ...
HOLD = 10  # ... each for 1 to this many steps
GAINED = 1e-12  # a rise smaller than this is rounding, not progress
TINY = 1e-6  # an affordance this small cannot promise a rise that rounding would show

# domains the learner solves whose learned skills break the promise (the examples are
# the same in an editable checkout and a plain install, tests/conftest.py)
PROPERTY_GAPS: dict[str, str] = {}


@dataclass
class Learned:
    name: str
    kb: object
    world: ProcessWorld
    inference: Inference
    processor: StateProcessor
    skills: list[str]
    starts: list[dict]  # where walks begin: the states of the learning run
    controls: list[tuple[object, str, float]]  # (entity id, attribute, max)
    planner: TaskPlanner  # reads a goal's own :veracity apart from its :conditions

    def served(self, goal, state) -> float:
        """The veracity a skill for `goal` promises to raise: the belief's, or for a
        concept with :conditions its own :veracity (the AND tree's node)."""
        parts = self.planner.parts(goal, state)
        if parts is not None and parts[0] is not None:
            return parts[0]
        return goal.veracity(state)


_CACHE: dict[Path, Learned] = {}


def prepare(session, skills: list[str]) -> Learned:
    """What the property needs of a session whose knowledge is complete."""
    kb = session.kb
    world = ProcessWorld(session.scenario, kb)
    inference = Inference(kb)
    start = world.perceive()
    # each state the run went through, as percepts (the world's history is by id)
    starts = [
        {etype: [{"id": e["id"], **seen[e["id"]]} for e in rows] for etype, rows in start.items()}
        for seen in session.agent.world.history
    ]
    controls = [
        (e["id"], attr, c.max)
        for (etype, attr), c in sorted(kb.controls.items())
        for e in start.get(etype, ())
        if attr in e
    ]
    processor = StateProcessor(kb, inference)
    return Learned(
        session.scenario.name, kb, world, inference, processor, skills, starts, controls, TaskPlanner(processor)
    )


def learned(domain: Path) -> Learned:
    """Learn the domain from scratch once; its goal must be reached."""
    if domain not in _CACHE:
        session = make_session(domain, learn=True)
        result = session.agent.run()
        assert result.achieved, f"learning {domain.stem} did not reach the goal: {result.reason}"
        _CACHE[domain] = prepare(session, [f.name for f in session.kb.learned if isinstance(f, ast.Skill)])
    return _CACHE[domain]


def step(d: Learned, percepts: dict, controls: dict) -> dict:
    """One step of the process world from these percepts under these controls."""
    world = d.world
    world.entities = copy.deepcopy(percepts)
    world.history = []
    world.act(controls)
    world.step()
    return world.perceive()


def walks(n_controls: int):
    """Segments (control vector, steps held), each value a fraction of its maximum."""
    vector = st.lists(st.floats(-1.0, 1.0), min_size=n_controls, max_size=n_controls)
    return st.lists(st.tuples(vector, st.integers(1, HOLD)), max_size=SEGMENTS)


def check_promise(d: Learned, begin: int, walk: list[tuple[list[float], int]]) -> int:
    """Walk from the run's state `begin`, testing every learned skill's instances in
    every state on the way; returns how many (intention, state) pairs were judged."""
    percepts = d.starts[begin % len(d.starts)]
    judged = judge(d, percepts)
    for fractions, steps in walk:
        controls = {(i, a): f * m for (i, a, m), f in zip(d.controls, fractions, strict=True)}
        for _ in range(steps):
            try:
                percepts = step(d, percepts, controls)
            except PugError:
                return judged  # an expression fault far from the start: no state to judge
            judged += judge(d, percepts)
    return judged


def horizon(d: Learned, skill: str):
    """For a chain's skill, the quantity its affordance promises to raise: a function of
    (intention, percepts) giving the affordance's ?now there (the target's core at the
    level's rest point); None for a one-step skill (the served veracity is judged)."""
    concept = d.kb.concepts[d.kb.skills[skill].conditions[0].type]
    now = concept.binds[0].expr if concept.binds else None
    if not (isinstance(now, ast.Call) and now.op.endswith("-rest")):
        return None
    fn = compile_expr(now, FunctionLibrary(d.kb.functions))
    patterns = tuple(CPattern(p) for p in concept.elements)

    def at(intention, percepts: dict) -> float:
        env = next(match_elements(patterns, percepts, intention.bindings()))
        return fn(env)

    return at


def floor(d: Learned, skill: str) -> float:
    """The gain below which a learned affordance declares no help: 0, or where drift
    balances the executed step the resolution of its ?umax (`analyse.resolution`). A
    rise up to it is no help the affordance could grade, so where the affordance is 0
    the step may still rise that much. 0 for a hand-written condition."""
    concept = d.kb.concepts[d.kb.skills[skill].conditions[0].type]
    gain = concept.binds[3].var if len(concept.binds) > 3 else None
    for clause in getattr(concept.veracity, "clauses", ()):
        test = clause.test
        if isinstance(test, ast.Call) and test.op == "<=" and getattr(test.args[0], "name", None) == gain:
            return test.args[1].value
    return 0.0


def judge(d: Learned, percepts: dict) -> int:
    """Check the promise for every learned skill's instances in one state."""
    try:
        state = d.inference.infer(percepts)
    except PugError:
        return 0
    judged = 0
    for name in d.skills:
        cskill = d.processor.skills[name]
        rest = horizon(d, name)
        below = max(GAINED, floor(d, name))
        structure = tuple(c for c in cskill.conditions if not c.is_concept)
        for intention in cskill.instances(state):
            target = intention.target
            if not 1e-9 < d.served(target, state) < 1.0 - 1e-9:
                continue
            if structure and next(match_conditions(structure, state, intention.bindings()), None) is None:
                continue  # a percept condition fails: the skill does not apply here at all
            if _one_entity_in_two_roles(d.kb.skills[name], intention.bindings()):
                continue  # its affordance is 0 by its first clause: the skill does not apply

            def measure(p: dict, intention=intention, target=target, rest=rest) -> float:
                return rest(intention, p) if rest else d.served(target, d.inference.infer(p))

            before = measure(percepts)
            affordance = cskill.affordance(intention, state)
            executed = d.processor.controls([intention], state)
            after = measure(step(d, percepts, executed))
            where = (name, intention.text(), percepts, affordance, before, after)
            judged += 1
            if affordance > TINY:
                if after <= before + GAINED and _serves_a_goal_reached(d, target, step(d, percepts, executed)):
                    continue  # the served skill's own target is reached: nothing is left for it to afford
                assert after > before + GAINED, ("affordance > 0 but the step does not help", where)
            elif affordance == 0.0:
                assert after <= before + below, ("affordance 0 but the executed step helps", where)
                still = measure(step(d, percepts, {}))
                if abs(still - before) <= GAINED:  # nothing else moves the target
                    env = intention.bindings()
                    full = {(instantiate(c.entity, env), c.attr): c.sign * c.max for c in cskill.controls}
                    after_full = measure(step(d, percepts, full))
                    assert after_full <= before + below, ("affordance 0 but a full step helps", where, after_full)
    return judged


def _serves_a_goal_reached(d: Learned, target, percepts: dict) -> bool:
    """Whether `target` is the affordance of a skill whose own target is fully held in
    `percepts`: a support's step that reaches it (the pump primed by the stroke that
    fills the bucket) leaves the served skill nothing to do, and its affordance 0."""
    served = serving(d.kb, target)
    if served is None:
        return False
    skill, env = served
    goal = goal_of(skill.target, env)
    return d.served(goal, d.inference.infer(percepts)) >= 1.0 - 1e-9


def _one_entity_in_two_roles(skill: ast.Skill, env: dict) -> bool:
    """Whether an instance binds the controlled entity to another of the skill's
    elements of its type too (a slider both the middle and an end): the learner's
    gains assume the control moves one role, and its affordance rules such an instance
    out (docs/learning.md, case 5)."""
    control = skill.control[0]
    mine = control.get("id")
    if not isinstance(mine, ast.Var) or mine.name not in env:
        return False
    return any(
        p.type == control.type
        and isinstance(v := p.get("id"), ast.Var)
        and v.name != mine.name
        and env.get(v.name) == env[mine.name]
        for p in skill.elements
    )


def _marks(name: str) -> list:
    reason = LEARNER_GAPS.get(name) or PROPERTY_GAPS.get(name)
    return [pytest.mark.xfail(reason=f"learner: {reason}", strict=True)] if reason else []


def _property(d: Learned, examples: int = 100, judged: list | None = None):
    """The hypothesis test over d; `judged` collects how many checks each example made."""

    @settings(  # examples pinned by the suite's profile and constant pool (tests/conftest.py)
        max_examples=examples,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(begin=st.integers(0, len(d.starts) - 1), walk=walks(len(d.controls)))
    def promise(begin, walk):
        n = check_promise(d, begin, walk)
        if judged is not None:
            judged.append(n)

    return promise


@pytest.mark.parametrize("domain", [pytest.param(p, id=p.stem, marks=_marks(p.stem)) for p in DOMAINS])
def test_learned_affordances_keep_the_promise(domain):
    d = learned(domain)
    assert d.skills
    judged: list[int] = []
    _property(d, judged=judged)()
    assert sum(judged) >= 50, f"only {sum(judged)} judgements: the draws miss the states that matter"


BAD = """
(include "{domain}")
(concept (always ^id (?r ?s)) :elements ((radio ^id ?r) (station ^id ?s)) :veracity 1.0)
(skill (tune-down-anyway ?r ?s)
  :elements ((radio ^id ?r) (station ^id ?s))
  :conditions ((always ^id (?r ?s)))
  :control ((radio ^id ?r ^knob -))
  :target (tuned ^id (?r ?s)))
(concept (never ^id (?r ?s)) :elements ((radio ^id ?r) (station ^id ?s)) :veracity 0.0)
(skill (tune-up-never ?r ?s)
  :elements ((radio ^id ?r) (station ^id ?s))
  :conditions ((never ^id (?r ?s)))
  :control ((radio ^id ?r ^knob +))
  :target (tuned ^id (?r ?s)))
"""


@pytest.mark.parametrize(
    ("skill", "message"),
    [("tune-down-anyway", "affordance > 0 but the step does not help"), ("tune-up-never", "affordance 0 but")],
)
def test_the_property_catches_a_false_affordance(tmp_path, skill, message):
    """The check can fail: a skill that claims to help everywhere (tuning down below
    the station) and one that claims never to help (tuning up) are both caught."""
    domain = next(p for p in DOMAINS if p.stem == "tuner")
    bad = tmp_path / "bad.pug"
    bad.write_text(BAD.format(domain=domain))
    d = prepare(make_session(domain, [bad], learn=False), [skill])
    with pytest.raises(AssertionError, match=message):
        _property(d, examples=50)()


def test_the_examples_do_not_depend_on_how_pug_is_installed():
    """Hypothesis draws some values from the constants of "local" modules: all of pug in
    an editable checkout, none of it in a plain install (CI's). tests/conftest.py
    empties that pool, so one seed gives the same examples in both (before, centrifuge
    and rocket failed only in a plain install)."""
    from hypothesis.internal.conjecture import providers

    assert len(providers._get_local_constants()) == 0
