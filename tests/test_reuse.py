"""Planning that does not repeat itself: a rollout from the state its last rollout
predicted reuses that trajectory, shifted by a step, and equals a fresh one."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest
from layouts import at_first_search, make_searches_fail

from pug import task
from pug.session import bundled, make_session
from pug.simulate import Simulator
from pug.task import GoalNode, TaskPlanner


def _planning_state():
    """The obstacle demo with the hand skills, a few cycles in: what the planner runs."""
    session = make_session(bundled("scenarios/avoid-obstacles.pug"), [bundled("kb/rover-skills.pug")], learn=False)
    agent = session.agent
    for _ in range(5):
        agent.step()
    state = agent.inference.infer(agent.world.perceive())
    trees = agent.task.plan(agent.goals, state, agent.threshold)
    intentions = [i for t in trees for i in t.executing()]
    return agent, state, intentions, [t.goal for t in trees]


def _summary(t):
    return t.utility, [(s, b.key, b.utility) for s, b in t.negatives], [s.percepts for s in t.states]


def test_a_rollout_from_the_predicted_state_reuses_the_last_and_equals_a_fresh_one():
    agent, state, intentions, goals = _planning_state()
    sim = Simulator(agent.processor)
    first = sim.rollout(state, intentions, goals, agent.threshold)
    simulated = sim.states_simulated
    again = sim.rollout(first.states[0], intentions, goals, agent.threshold)
    assert sim.reused == 1
    assert sim.states_simulated - simulated == 1  # only the new last state
    fresh = Simulator(agent.processor).rollout(first.states[0], intentions, goals, agent.threshold)
    assert _summary(again) == _summary(fresh)


def test_a_rollout_asked_again_from_the_same_state_is_not_simulated_again():
    agent, state, intentions, goals = _planning_state()
    sim = Simulator(agent.processor)
    first = sim.rollout(state, intentions, goals, agent.threshold)
    simulated = sim.states_simulated
    assert sim.rollout(state, intentions, goals, agent.threshold) is first
    assert sim.states_simulated == simulated and sim.again == 1
    # a state whose tables changed since (Inference.complete fills one in place) is
    # simulated afresh
    name = next(iter(state.beliefs))
    state.beliefs[name] = dict(state.beliefs[name])
    again = sim.rollout(state, intentions, goals, agent.threshold)
    assert again is not first and sim.states_simulated == simulated + len(first.states)
    assert _summary(again) == _summary(first)


def test_a_shifted_rollout_asked_again_is_simulated_afresh():
    """A trajectory shifted from the last prediction is the state's only to a
    tolerance: asked again, the same state gets what stepping from it gives."""
    agent, state, intentions, goals = _planning_state()
    sim = Simulator(agent.processor)
    first = sim.rollout(state, intentions, goals, agent.threshold)
    shifted = sim.rollout(first.states[0], intentions, goals, agent.threshold)
    assert sim.reused == 1
    simulated = sim.states_simulated
    again = sim.rollout(first.states[0], intentions, goals, agent.threshold)
    assert again is not shifted and sim.again == 0
    assert sim.states_simulated == simulated + len(again.states)
    fresh = Simulator(agent.processor).rollout(first.states[0], intentions, goals, agent.threshold)
    assert _summary(again) == _summary(fresh)


def test_a_state_off_the_prediction_is_simulated_afresh():
    agent, state, intentions, goals = _planning_state()
    sim = Simulator(agent.processor)
    first = sim.rollout(state, intentions, goals, agent.threshold)
    moved = {t: [dict(r) for r in rows] for t, rows in first.states[0].percepts.items()}
    moved["object"][0]["distance"] += 1e-3  # the world did not do what the model said
    sim.rollout(agent.inference.infer(moved), intentions, goals, agent.threshold)
    assert sim.reused == 0


def test_searches_back_off_while_they_keep_failing(monkeypatch):
    from pug import motion

    _agent, planner, state, trees = at_first_search()
    searched = make_searches_fail(monkeypatch, planner)
    for _ in range(20):
        planner.plan(trees, state)
    # 8 failures, then searches 1, 2 and 4 cycles apart (skipped cycles keep the plan)
    assert motion.HOPELESS_AFTER == 8
    assert len(searched) == 8 + 3
    assert planner.committed


def test_searches_back_off_when_the_world_goes_nowhere_for_a_horizon(monkeypatch):
    """Every search finds a harmless plan that moves, but the world stands still (the
    same state planned again and again, as for a robot dithering against a wall): once
    a horizon has passed without progress the searches count as failed and back off."""
    from pug import motion

    _agent, planner, state, trees = at_first_search()
    searched = []
    search = planner.search
    monkeypatch.setattr(planner, "search", lambda *args: searched.append(1) or search(*args))
    monkeypatch.setattr(planner, "_still_valid", lambda *args: [])
    planner._failed = planner._skip = 0
    horizon = planner.simulator.horizon
    calls = 1 + horizon + motion.HOPELESS_AFTER  # the first sets the best; 8 fail after the horizon
    for _ in range(calls):
        planner.plan(trees, state)
    # the first call is the state the last search predicted: its plan stands; then clean
    # searches, none skipped, until 8 have failed
    assert planner._clean and len(searched) == calls - 1
    for _ in range(11):
        planner.plan(trees, state)
    assert len(searched) == calls - 1 + 3  # then 1, 2 and 4 cycles kept between searches


# A gap of 0.4 between two posts, barely wider than the robot (0.3 across) and its
# margin: the search runs a few times and its plans predict no harm once chosen.
NARROW_GAP = """(include "{rover}")
(scenario narrow-gap
  :world rover2d
  :entities ((robot ^id R1 ^x 1.0 ^y 5.0 ^heading 0.0 ^radius 0.15 ^fuel 50.0)
             (object ^id A ^type obstacle ^x 3.5 ^y 5.5 ^radius 0.3)
             (object ^id B ^type obstacle ^x 3.5 ^y 4.5 ^radius 0.3)
             (object ^id T ^type target ^x 6.0 ^y 5.0 ^radius 0.4))
  :goals ((robot-at ^id (R1 T)))
  :max-cycles 600)
"""


def _narrow_gap(tmp_path, *, reuse: bool = True):
    """The narrow gap learned from scratch: (agent, cycles searched, cycles kept by reuse)."""
    from pug import motion

    path = tmp_path / "narrow-gap.pug"
    path.write_text(NARROW_GAP.format(rover=bundled("kb/rover.pug")), encoding="utf-8")
    agent = make_session(path, [], learn=True).agent
    searched, kept = [], []
    search, foresaw = motion.MotionPlanner.search, motion.MotionPlanner._foresaw

    def counted_search(planner, *args):
        searched.append(agent.cycle)
        return search(planner, *args)

    def counted_foresaw(planner, *args):
        out = reuse and foresaw(planner, *args)
        if out:
            kept.append(agent.cycle)
        return out

    patch = pytest.MonkeyPatch()
    patch.setattr(motion.MotionPlanner, "search", counted_search)
    patch.setattr(motion.MotionPlanner, "_foresaw", counted_foresaw)
    return agent, searched, kept, patch


def test_a_search_whose_prediction_comes_true_is_not_repeated(tmp_path):
    """While the world does what the chosen plan predicted and nothing new comes into the
    horizon, the plan stands without a search; the run is as good as searching anew."""
    outcomes = {}
    for reuse in (True, False):
        agent, searched, kept, patch = _narrow_gap(tmp_path, reuse=reuse)
        try:
            result = agent.run()
        finally:
            patch.undo()
        assert result.achieved and result.collisions == 0
        outcomes[reuse] = (len(searched), len(kept), result.cycles)
    (searches, kept, cycles), (searches_without, kept_without, cycles_without) = outcomes[True], outcomes[False]
    assert kept >= 10 and kept_without == 0
    assert searches < searches_without
    assert abs(cycles - cycles_without) <= 10


def test_a_state_off_the_prediction_or_a_plan_foreseeing_harm_is_searched_again(tmp_path):
    agent, searched, kept, patch = _narrow_gap(tmp_path)
    try:
        while not kept:  # up to the first cycle the last search's plan is kept
            agent.step()
        planner = agent.motion
        state = agent.inference.infer(agent.world.perceive())
        trees = agent.task.plan(agent.goals, state, agent.threshold)
        planner._still_valid = lambda *args: []  # judge the reuse rule alone
        expected, committed = planner._expected, planner.committed
        predicted = agent.inference.infer(expected.states[0].percepts)
        moved = {t: [dict(r) for r in rows] for t, rows in expected.states[0].percepts.items()}
        moved["object"][0]["distance"] += 1e-3  # the world did not do what the model said
        base = list(dict.fromkeys(i for t in trees for i in t.executing()))
        before = len(searched)
        planner.plan(trees, predicted)  # the prediction came true, nothing new: kept
        assert len(searched) == before and planner.committed == committed
        planner._expected = expected
        planner.plan(trees, agent.inference.infer(moved))
        assert len(searched) == before + 1
        # the prediction came true, but the plan in force foresees harm (the bare task
        # plan, predicted to pass too close): search again
        assert planner.simulator.rollout(predicted, base, agent.goals, agent.threshold).negatives
        planner._expected, planner.committed = expected, base
        planner.plan(trees, predicted)
        assert len(searched) == before + 2
    finally:
        patch.undo()


# ---------------------------------------------------------------- task trees


def _tree(node):
    """A goal tree with every number in full, for comparing two planners' trees."""
    return (
        node.goal,
        node.veracity,
        node.retrieval_failed,
        [_tree(c) for c in node.conditions],
        [(o.intention, o.affordance, o.executing, [_tree(s) for s in o.subgoals]) for o in node.options],
    )


@pytest.mark.parametrize(
    "scenario, kbs",
    [
        ("turn-and-approach", ["kb/rover-skills.pug"]),
        ("avoid-obstacles", ["kb/rover-skills.pug"]),
        ("cart", ["kb/cart-skills.pug"]),
        ("approach", []),  # no skill: a retrieval failure every cycle
    ],
)
def test_a_reused_task_tree_equals_a_fresh_expansion_every_cycle(scenario, kbs):
    session = make_session(bundled(f"scenarios/{scenario}.pug"), [bundled(k) for k in kbs], learn=False)
    agent = session.agent
    failures, fresh_failures = [], []
    agent.task.on_failure = lambda goal, where: failures.append((goal, where))
    while agent.result is None:
        state = agent.inference.infer(agent.world.perceive(), agent._demand())  # as the cycle infers
        fresh = TaskPlanner(
            agent.processor, on_failure=lambda g, w: fresh_failures.append((g, w)), threshold=agent.threshold
        )
        failures.clear()
        fresh_failures.clear()
        kept = agent.task.plan(agent.goals, state, agent.threshold)
        assert [_tree(t) for t in kept] == [_tree(t) for t in fresh.plan(agent.goals, state, agent.threshold)]
        assert failures == fresh_failures  # retrieval failures are reported on reuse too
        agent.step()
    assert agent.task.reused > agent.result.cycles // 2  # the point: most cycles reuse the tree


def test_a_tree_is_expanded_afresh_when_an_affordance_changes_its_class():
    """A skill waiting at affordance 0 that becomes runnable changes the tree's shape."""
    session = make_session(bundled("scenarios/turn-and-approach.pug"), [bundled("kb/rover-skills.pug")], learn=False)
    agent = session.agent
    state = agent.inference.infer(agent.world.perceive())
    planner = TaskPlanner(agent.processor, threshold=agent.threshold)
    before = planner.plan(agent.goals, state, agent.threshold)
    facing = {t: [dict(r) for r in rows] for t, rows in state.percepts.items()}
    facing["object"][0]["angle"] = 0.0  # the target straight ahead: move-to is afforded in full
    now = agent.inference.infer(facing)
    after = planner.plan(agent.goals, now, agent.threshold)
    assert planner.reused == 0
    assert [_tree(t) for t in after] == [
        _tree(t)
        for t in TaskPlanner(agent.processor, threshold=agent.threshold).plan(agent.goals, now, agent.threshold)
    ]
    assert [_tree(t) for t in after] != [_tree(t) for t in before]


# ------------------------------------------------------------ the task plan's replay

DOMAINS = sorted((Path(__file__).parent / "domains").glob("*.pug"))


def _replayed_nodes(checks: list[tuple]) -> list:
    return [c[4] for c in checks if c[0] == "v" and c[4] is not None] + [
        n for c in checks if c[0] == "score" for n in c[4]
    ]


def _node_values(nodes: list) -> list[str]:
    # repr: a NaN veracity must come out NaN on both paths
    return [repr(n.veracity if isinstance(n, GoalNode) else n.affordance) for n in nodes]


def _cross_checked(monkeypatch) -> Counter:
    """Every replay runs the reference first, then the straight-line code, which must
    agree on the outcome and leave every node it refreshes with the same value."""
    kinds: Counter = Counter()
    straight = task.straight_replay

    def checked(planner, checks):
        fast = straight(planner, checks)
        nodes = _replayed_nodes(checks)

        def replay(state):
            report, planner.on_failure = planner.on_failure, None  # report failures once
            try:
                want = planner._replay(checks, state)
            finally:
                planner.on_failure = report
            want_values = _node_values(nodes)
            got = fast(state)
            assert got == want, [c[0] for c in checks]
            assert _node_values(nodes) == want_values
            kinds.update(c[0] + ("-negated" if c[0] == "v" and c[1].negated else "") for c in checks)
            kinds["held" if got else "broke"] += 1
            return got

        return replay

    monkeypatch.setattr(task, "straight_replay", checked)
    return kinds


SPIN = """(include "{dial}")

(skill (spin ?d)
  :elements ((dial ^id ?d ^twist ?u))
  :control ((dial ^id ?d ^twist 0.2))
  :target (dial-set ^id ?d))
"""


@pytest.mark.parametrize(
    "scenario, kbs, learn, kind",
    [
        (bundled("scenarios/turn-and-approach.pug"), [bundled("kb/rover-skills.pug")], False, "score"),
        (bundled("scenarios/avoid-obstacles.pug"), [bundled("kb/rover-skills.pug")], False, "score"),
        (bundled("scenarios/avoid-obstacles.pug"), [bundled("kb/rover.pug")], True, "score"),
        # a skill whose :elements read a dynamic attribute (the twist it sets): its
        # instances are retrieved again on every replay
        (Path(__file__).parent / "domains" / "dial.pug", ["spin"], False, "retrieve"),
        # no skill and no learner: the retrieval failure is reported again on every replay
        (Path(__file__).parent / "domains" / "dial.pug", [], False, "fail"),
    ],
    ids=["turn-and-approach", "obstacles-hand", "obstacles-learning", "dynamic-elements", "no-skill"],
)
def test_the_straight_replay_equals_the_reference(monkeypatch, tmp_path, scenario, kbs, learn, kind):
    kinds = _cross_checked(monkeypatch)
    if kbs == ["spin"]:
        kbs = [tmp_path / "spin.pug"]
        kbs[0].write_text(SPIN.format(dial=scenario.as_posix()))
    failures = []
    session = make_session(scenario, kbs, learn=learn)
    report = session.agent.task.on_failure
    session.agent.task.on_failure = lambda goal, where: failures.append(session.agent.cycle) or report(goal, where)
    session.agent.run()
    assert kinds["held"] > 20 and kinds[kind] > 20
    if kind == "fail":  # reported once a cycle, not twice by the check above
        assert len(failures) > 20 and len(failures) == len(set(failures))


def _domain_cases(every: int):
    out = []
    for n, path in enumerate(DOMAINS):
        marks = [] if n % every == 0 else [pytest.mark.slow]
        out.append(pytest.param(path, id=path.stem, marks=marks))
    return out


@pytest.mark.parametrize("domain", _domain_cases(every=8))
def test_the_straight_replay_equals_the_reference_on_the_domains(monkeypatch, domain):
    """Learning from scratch, so replays meet learned skills, negated goals and
    composite goals' parts, as the domains have them (over all 166 domains: 6,171
    replays, 675 of them broken; a few domains never replay, relearning every cycle
    until their goal holds)."""
    _cross_checked(monkeypatch)
    make_session(domain, [], learn=True).agent.run()
