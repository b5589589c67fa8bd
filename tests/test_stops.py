"""The stuck rule (pug/stops.py, docs/semantics.md "Running"): a run in which nothing
the agent does moves anything ends after 25 cycles, but never one that the world's
own processes are still carrying to the goal."""

from __future__ import annotations

import pytest

import pug

# The rain fills the tank by itself; the pump can only drain it. "full" is graded only
# above half (so for the first cycles the goal's veracity does not move at all).
RAIN = """\
(control pump ^rate :max 1.0)
(concept (full ^id ?t)
  :elements ((tank ^id ?t ^level ?l))
  :veracity (max 0.0 (min 1.0 (/ (- ?l 5.0) 5.0))))
(process (raining ?t)
  :elements ((tank ^id ?t ^level ?l ^rain ?w))
  :changes ((tank ^id ?t ^level ?w)))
(process (pumping ?p ?t)
  :elements ((pump ^id ?p ^rate ?u ^tank ?t) (tank ^id ?t ^level ?l))
  :changes ((tank ^id ?t ^level (* -0.1 (max 0.0 ?u)))))
(motive (full ^id ?t) :function 1.0 :type achievement)
(scenario rain
  :world process
  :entities ((tank ^id T1 ^level 2.0 ^rain RAIN) (pump ^id P1 ^tank T1))
  :goals ((full ^id T1))
  :max-cycles 300)
"""

# A hand-written skill that only keeps the pump off: it runs, and its control is zero.
WAIT = """\
(skill (wait-for-rain ?t ?p)
  :elements ((tank ^id ?t) (pump ^id ?p ^tank ?t))
  :control ((pump ^id ?p ^rate 0.0))
  :target (full ^id ?t))
"""


def _run(tmp_path, rain: float, skills: str = ""):
    path = tmp_path / "rain.pug"
    path.write_text(RAIN.replace("RAIN", str(rain)) + skills, encoding="utf-8")
    return pug.Agent(pug.load(path), scenario="rain", learn=False).run()


@pytest.mark.parametrize("skills", ["", WAIT], ids=["no intention runs", "every control is zero"])
def test_a_run_the_world_carries_to_the_goal_is_not_stuck(tmp_path, skills):
    """Idle for 80 cycles, 30 of them with the goal's veracity at 0, while the rain
    fills the tank: the run reaches the goal."""
    result = _run(tmp_path, 0.1, skills)
    assert result.achieved, result.reason
    assert 75 <= result.cycles <= 85


@pytest.mark.parametrize("skills", ["", WAIT], ids=["no intention runs", "every control is zero"])
def test_an_idle_run_the_world_does_not_carry_there_still_stops(tmp_path, skills):
    """Rain too slight to fill the tank before the cycle limit (or none at all): the
    world changes, or not, but nothing brings the goal, so it stops after 25 cycles."""
    for rain in (0.001, 0.0):
        result = _run(tmp_path, rain, skills)
        assert not result.achieved
        assert result.reason.startswith("stuck: ") and result.cycles <= 30, (rain, result.reason, result.cycles)
