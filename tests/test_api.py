"""The decision cycle stepped one cycle at a time: `Agent.step()` records, and
`Agent.run()` as a loop over it."""

from __future__ import annotations

import pytest
from conftest import ROVER_SKILLS, SCENARIOS

from pug.session import make_session


def session(name="approach", **kw):
    return make_session(SCENARIOS / f"{name}.pug", [ROVER_SKILLS], learn=False, **kw)


def test_stepping_by_hand_gives_the_same_result_as_run():
    whole = session().agent.run()
    agent = session().agent
    records = []
    while agent.result is None:
        records.append(agent.step())
    assert agent.result == whole
    assert [r.cycle for r in records] == list(range(whole.cycles + 1))
    assert [r.done for r in records] == [False] * whole.cycles + [True]
    assert records[-1].reason == whole.reason == "goals achieved"


def test_a_record_holds_beliefs_intentions_and_controls():
    agent = session().agent
    first = agent.step()
    assert first.cycle == 0 and not first.done
    assert first.beliefs["(robot-at ^id (R1 O1))"] == pytest.approx(0.755)
    assert first.intentions == ["(move-to R1 O1)"]
    # the control rule S x M x (1 - V): +1 x 0.1 x (1 - 0.755)
    assert first.controls == {("R1", "move-rate"): pytest.approx(0.0245)}
    assert agent.step().cycle == 1


def test_stepping_after_the_end_is_an_error():
    agent = session(max_cycles=3).agent
    result = agent.run()
    assert (result.cycles, result.reason) == (3, "cycle limit")
    with pytest.raises(RuntimeError, match="over"):
        agent.step()
