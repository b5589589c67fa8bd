"""Planning that does not repeat itself: a rollout from the state its last rollout
predicted reuses that trajectory, shifted by a step, and equals a fresh one."""

from __future__ import annotations

import pytest
from layouts import at_first_search

from pug.session import bundled, make_session
from pug.simulate import Simulator
from pug.task import TaskPlanner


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
    searched = []
    search = planner.search

    def failing(*args):  # every search finds nothing harmless that moves
        searched.append(1)
        out = search(*args)
        planner._clean = False
        return out

    monkeypatch.setattr(planner, "search", failing)
    monkeypatch.setattr(planner, "_still_valid", lambda *args: [])
    planner._failed = planner._skip = 0
    for _ in range(20):
        planner.plan(trees, state)
    # 8 failures, then searches 1, 2 and 4 cycles apart (skipped cycles keep the plan)
    assert motion.HOPELESS_AFTER == 8
    assert len(searched) == 8 + 3
    assert planner.committed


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
        state = agent.inference.infer(agent.world.perceive())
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
