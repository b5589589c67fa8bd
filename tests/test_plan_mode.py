"""The trace's plan `mode` says what motion planning did on the cycle: `search` exactly
on the cycles it searched, also when the search picked the plan already in force
(clutter seed 303, cycles 17-20, were labelled `kept`)."""

from __future__ import annotations

import pytest

from pug.agent import Agent
from pug.events import PLAN, Bus
from pug.learn import Learner
from pug.motion import MotionPlanner
from pug.session import bundled
from pug.sweep import Spec, _load
from pug.worlds import WORLDS


@pytest.mark.parametrize("family, seed, cycles", [("clutter", 303, 25), ("obstacles", 1, 120)])
def test_the_mode_is_search_exactly_when_the_planner_searched(monkeypatch, family, seed, cycles):
    searched: dict[int, MotionPlanner] = {}
    plans: list[tuple[dict, bool]] = []
    search = MotionPlanner.search

    def recorded(self, *args):
        searched[agent.cycle] = self
        return search(self, *args)

    def plan(record: dict) -> None:  # the final pass's planner is the agent's at emission
        plans.append((record, searched.get(record["cycle"]) is agent.motion))

    monkeypatch.setattr(MotionPlanner, "search", recorded)
    kb0, _family, sampler, _files = _load(Spec(str(bundled(f"scenarios/families/{family}.pug"))))
    scenario = sampler.instance(seed)
    kb = kb0.fork()
    bus = Bus()
    bus.subscribe(plan, [PLAN])
    world = WORLDS[scenario.world](scenario, kb)
    learner = Learner(kb, scenario=scenario.name)
    agent = Agent(kb, scenario, world, learner=learner, bus=bus, max_cycles=cycles)
    agent.run()
    assert [r["mode"] == "search" for r, _ in plans] == [did for _, did in plans]
    assert any(did for _, did in plans)
