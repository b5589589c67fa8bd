"""Planning in clutter (issue 13): a target behind the robot is faced, not backed toward.

Moving forward and backward are equally good for `robot-at` over the range of places
the target can be (the move's gain is symmetric in the angle). Only backing can end
in `robot-backing-into` (a harm that reads ^move-rate), so the learner takes
`move-rate +`, and the task planner pursues that skill's affordance (a turn) before it
asks for the other sign (paper §3.3's 120° example; docs/semantics.md §4). Backing all
the way through clutter squeezed the robot between obstacles it saw only through the
rear cone (clutter seeds 24 and 26 of the previous rounds).
"""

from __future__ import annotations

import pytest
from layouts import min_clearance, run_learning

from pug.expr import FunctionLibrary
from pug.learn.analyse import harm_free
from pug.learn.retrieve import Control
from pug.session import bundled
from pug.sweep import Spec, run_instance
from pug.syntax.loader import load

ROVER = bundled("kb/rover.pug")
MOVE = Control("robot", "move-rate", "?r", 0.1)
TURN = Control("robot", "turn-rate", "?r", 5.0)


def _harm_free(tmp_path, text: str, control: Control) -> dict[float, bool]:
    path = tmp_path / "rover.pug"
    path.write_text(text, encoding="utf-8")
    kb = load([path])
    return harm_free(kb, control, FunctionLibrary(kb.functions))


def test_only_backing_can_end_in_a_harm_so_forward_is_the_harm_free_move(tmp_path):
    text = ROVER.read_text()
    assert _harm_free(tmp_path, text, MOVE) == {1.0: True, -1.0: False}
    assert _harm_free(tmp_path, text, TURN) == {1.0: True, -1.0: True}  # no harm reads the turn
    # from the knowledge, not built in: guard the harm on moving forward instead
    flipped = text.replace("((>= ?m 0.0) 0.0)", "((<= ?m 0.0) 0.0)")
    assert flipped != text
    assert _harm_free(tmp_path, flipped, MOVE) == {1.0: False, -1.0: True}
    # a harm no motive values below 0 weighs nothing
    harmless = text.replace(
        "(motive (robot-backing-into ^id (?r ?o))\n  :function -100.0",
        "(motive (robot-backing-into ^id (?r ?o))\n  :function 0.0",
    )
    assert harmless != text
    assert _harm_free(tmp_path, harmless, MOVE) == {1.0: True, -1.0: True}


BEHIND = """(include "{rover}")
(scenario behind
  :world rover2d
  :entities ((robot ^id R1 ^x 2.0 ^y 5.0 ^heading {heading} ^radius 0.15 ^fuel 50.0)
             (object ^id T ^type target ^x 7.0 ^y {ty} ^radius 0.4))
  :goals ((robot-at ^id (R1 T)))
  :max-cycles 1500)
"""


def _learned_skills(records) -> list[str]:
    return [r["name"] for r in records if r["type"] == "learned" and r["kind"] == "skill"]


@pytest.mark.parametrize(("heading", "ty"), [(170.0, 5.0), (-150.0, 6.0), (120.0, 3.0)])
def test_a_target_behind_is_faced_then_approached_forward(tmp_path, heading, ty):
    result, _trace, records = run_learning(
        BEHIND.replace("{heading}", str(heading)).replace("{ty}", str(ty)), tmp_path, "behind"
    )
    assert result.achieved
    skills = _learned_skills(records)
    assert skills[0] == "move-plus-to-robot-at"
    assert not any(s.startswith("move-minus") for s in skills)
    assert any(s.startswith("turn-") and s.endswith("-for-move-plus") for s in skills)
    rates = [r["controls"].get("R1", {}).get("move-rate", 0.0) for r in records if r["type"] == "cycle"]
    assert rates and min(rates) >= 0.0  # it never reverses


@pytest.mark.slow
@pytest.mark.parametrize("seed", [24, 26])
def test_the_backing_squeezes_of_clutter_are_gone(seed):
    """Both started with the target behind; backing, 24 touched an obstacle and stuck,
    26 stuck between two obstacles 0.6 apart."""
    row = run_instance(Spec(str(bundled("scenarios/families/clutter.pug")), seed=seed), 0)
    assert row["achieved"], row
    assert row["collisions"] == 0
    assert row["min_clearance"] >= 0.05


@pytest.mark.slow
@pytest.mark.parametrize("seed", [490, 772])
def test_a_danger_still_learns_the_other_sign_first(seed):
    """Taking a waiting skill's conditions before the other sign is for achievement
    goals only: for (not (robot-too-close ...)) it left the margin's move pulling
    against the approach (490: controls cancel) or nothing running (772)."""
    row = run_instance(Spec(str(bundled("scenarios/families/obstacles.pug")), seed=seed), 0)
    assert row["achieved"], row
    assert row["collisions"] == 0


def test_a_target_behind_past_obstacles_is_approached_forward_with_a_margin(tmp_path):
    """The forward approach past obstacles keeps the margin (a behind start with two
    obstacles on the way)."""
    text = BEHIND.replace("{heading}", "180.0").replace("{ty}", "5.0")
    text = text.replace(
        "(object ^id T",
        "(object ^id B1 ^type obstacle ^x 4.2 ^y 5.3 ^radius 0.3)\n"
        "             (object ^id B2 ^type obstacle ^x 5.4 ^y 4.4 ^radius 0.3)\n"
        "             (object ^id T",
    )
    result, trace, records = run_learning(text, tmp_path, "behind-obstacles")
    assert result.achieved and result.collisions == 0
    assert min_clearance(trace) >= 0.05
    rates = [r["controls"].get("R1", {}).get("move-rate", 0.0) for r in records if r["type"] == "cycle"]
    assert min(rates) >= 0.0
