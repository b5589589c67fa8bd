"""When a run that has not reached its goals should stop, and why (docs/trace.md).

Two rules, checked once a cycle after the controls are computed:

* **Cancelling controls.** Two intentions drive one control attribute in opposite
  directions and take away more than half of each other's effect (|sum| <= CANCEL_RATIO
  x the larger contribution). When that has held for CANCEL_CYCLES cycles in a row, no
  other control is acting (every attribute with a non-zero value is one that cancels:
  a turn while the moves cancel is progress of another kind, e.g. a robot backing off to
  turn), the same intentions ran throughout, and the veracities of the goals and of the
  running intentions' targets, summed, have moved by less than PROGRESS over those
  cycles (one goal's gain is the other's loss: the sum stands still), nothing will
  change it: the planners see (nearly) the same state and choose the same
  intentions.
  The stop names the attribute, the intentions with their contributions, and the cycle
  the cancelling began. A cancellation that lasts NOTICE_CYCLES is told in the story
  even when the goals still progress (e.g. two turns cancel while the robot moves on).
* **Stuck.** For STUCK_CYCLES cycles in a row no intention runs, or every control is
  zero, or the world's state does not change at all. Idle is not stuck while the world
  still moves and the agent's own model (`coasting`: its processes rolled forward under
  the running intentions, to the cycle limit) predicts that this carries the goals to
  achievement: a tank the rain fills, a level that drifts to its mark. Then the count
  starts again, so the prediction is asked once every STUCK_CYCLES cycles at most.

The cycle limit and fuel are checked by the agent itself.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

CANCEL_CYCLES = 8
NOTICE_CYCLES = 3
CANCEL_RATIO = 0.5
# Summed veracity gained over CANCEL_CYCLES below which nothing progresses. Far below the
# motion planner's own stall test (motion.STALL over a whole horizon), so a planner that
# re-plans when its committed set stalls always gets its chance first: controls that
# cancel while the robot creeps on, ever more slowly, are the planner's to resolve.
PROGRESS = 1e-6
STUCK_CYCLES = 25
ZERO = 1e-9

Key = tuple[object, str]  # (entity id, control attribute)
Contributions = dict[Key, list[tuple[str, float]]]  # -> [(intention text, value)]


@dataclass(frozen=True, slots=True)
class Cancel:
    entity: str
    attribute: str
    contributions: tuple[tuple[str, float], ...]  # (intention text, value)
    since: int

    def text(self) -> str:
        parts = " and ".join(f"{i} {v:+.4g}" for i, v in self.contributions)
        return f"{self.entity} ^{self.attribute}: {parts} cancel since cycle {self.since}"

    def record(self) -> dict:
        return {
            "entity": self.entity,
            "attribute": self.attribute,
            "contributions": [{"intention": i, "value": v} for i, v in self.contributions],
            "since": self.since,
        }


def cancelling(contributions: Contributions) -> dict[Key, list[tuple[str, float]]]:
    """The control attributes whose contributions cancel, with those contributions."""
    out = {}
    for key, parts in contributions.items():
        values = [v for _i, v in parts]
        if not any(v > ZERO for v in values) or not any(v < -ZERO for v in values):
            continue
        if abs(sum(values)) <= CANCEL_RATIO * max(abs(v) for v in values):
            out[key] = [(i, v) for i, v in parts if abs(v) > ZERO]
    return out


@dataclass(frozen=True, slots=True)
class Stop:
    reason: str  # as in RunResult.reason and the summary record
    cause: dict  # the `stop` record's cause: {"kind": ..., ...}


@dataclass
class StopWatch:
    """Carries the counts across cycles; `observe` returns a Stop or None."""

    idle: int = 0
    last_truth: dict | None = None
    since: dict[Key, int] = field(default_factory=dict)  # cancelling key -> first cycle
    noticed: set = field(default_factory=set)
    progress: deque = field(default_factory=lambda: deque(maxlen=CANCEL_CYCLES))  # summed veracities
    running: frozenset = frozenset()  # the intentions the progress window was measured under

    def observe(
        self,
        cycle: int,
        intentions: list,
        controls: dict,
        contributions: Contributions,
        progress,
        truth,
        coasting: Callable[[], bool] | None = None,
    ) -> tuple[Stop | None, list[Cancel]]:
        """Returns the stop (if the run must end) and cancellations to tell now.
        `progress()`: the goals' and the running intentions' targets' veracities,
        summed; asked for only while some controls cancel. The cancel stop needs
        CANCEL_CYCLES cycles of cancelling in a row, so a window kept only over such
        cycles holds exactly the sums the rule reads. `coasting()`: whether the world,
        left as the agent now acts on it, reaches the goals (asked only before an idle
        stop while the world still moves)."""
        now = cancelling(contributions) if contributions else {}
        for key in list(self.since):
            if key not in now:
                del self.since[key]
                self.noticed.discard(key)
        running = frozenset(intentions)
        if running != self.running or not now:
            self.running = running
            self.progress.clear()  # a sum over other targets, or no cancelling: not read
        gained, window = 0.0, False
        if now:
            value = progress()
            self.progress.append(value)
            gained = value - self.progress[0]
            window = len(self.progress) == CANCEL_CYCLES
        acting = any(abs(v) > ZERO for key, v in controls.items() if key not in now)
        notices = []
        stop = None
        for key, parts in now.items():
            first = self.since.setdefault(key, cycle)
            cancel = Cancel(str(key[0]), key[1], tuple(parts), first)
            lasted = cycle - first + 1
            if lasted >= NOTICE_CYCLES and key not in self.noticed:
                self.noticed.add(key)
                notices.append(cancel)
            if stop is None and lasted >= CANCEL_CYCLES and window and not acting and abs(gained) <= PROGRESS:
                stop = Stop(f"stuck: controls cancel — {cancel.text()}", {"kind": "cancel", **cancel.record()})
        if stop is not None:
            return stop, notices
        if not intentions:
            why = "no intention runs"
        elif all(abs(v) < ZERO for v in controls.values()):
            why = "every control is zero"
        elif truth == self.last_truth:
            why = "the world does not change"
        else:
            why = None
        moving = truth != self.last_truth
        self.last_truth = truth
        self.idle = self.idle + 1 if why else 0
        if why and self.idle >= STUCK_CYCLES:
            if moving and coasting is not None and coasting():  # the world does the work
                self.idle = 0
                return None, notices
            stop = Stop(f"stuck: {why}", {"kind": "idle", "why": why, "since": cycle - self.idle + 1})
        return stop, notices
