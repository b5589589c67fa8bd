"""Mental simulation (paper §2.2): roll the agent's own processes forward under a set
of intentions, re-inferring beliefs each step, and sum the motives' utilities.

It never touches the world. Each simulated step is one decision cycle as the agent
would live it: every intention whose affordance is above zero in that state sets its
controls (S x M x (1 - V)); the processes predict the increments; beliefs and
utilities are inferred anew. A trajectory's utility is the plain (undiscounted) sum of
its states' utilities (docs/semantics.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from pug.beliefs import Belief, BeliefState
from pug.state import Goal, Intention, StateProcessor, apply_increments, with_controls

DEFAULT_HORIZON = 40


@dataclass
class Trajectory:
    states: list[BeliefState]
    utility: float
    negatives: list[tuple[int, Belief]] = field(default_factory=list)  # (step, belief with utility < 0)

    def first_negatives(self) -> list[Belief]:
        """Distinct negative-utility beliefs, in the order they are first predicted."""
        seen: dict[tuple, Belief] = {}
        for _step, b in self.negatives:
            seen.setdefault(b.key, b)
        return list(seen.values())


class Simulator:
    def __init__(self, processor: StateProcessor, horizon: int = DEFAULT_HORIZON) -> None:
        self.processor = processor
        self.inference = processor.inference
        self.horizon = horizon
        self.control_attrs = processor.kb.control_attrs()
        self.states_simulated = 0
        # the tables motives can value, in the order beliefs are kept (concept order)
        heads = {m.head.type for m in processor.kb.motives}
        self.valued = [c.name for c in self.inference.concepts if c.name in heads]

    def step(self, state: BeliefState, intentions: Sequence[Intention]) -> BeliefState:
        """The predicted next belief state under these intentions."""
        active = [i for i in intentions if self.processor.skills[i.skill].affordance(i, state) > 0.0]
        controls = self.processor.controls(active, state)
        percepts = with_controls(state.percepts, controls, self.control_attrs)
        increments = self.processor.predict(BeliefState(percepts, state.beliefs, state.layer))
        self.states_simulated += 1
        return self.inference.infer(apply_increments(percepts, increments))

    def rollout(
        self,
        state: BeliefState,
        intentions: Sequence[Intention],
        goals: Sequence[Goal] = (),
        threshold: float = 1.0,
        horizon: int | None = None,
    ) -> Trajectory:
        states = []
        utility = 0.0
        negatives: list[tuple[int, Belief]] = []
        current = state
        for t in range(horizon or self.horizon):
            current = self.step(current, intentions)
            states.append(current)
            beliefs = current.beliefs
            now = 0.0
            for name in self.valued:
                for b in beliefs.get(name, {}).values():
                    if b.utility:
                        utility += b.utility
                        now += b.utility
                        if b.utility < 0.0:
                            negatives.append((t, b))
            if goals and all(g.veracity(current) >= threshold for g in goals):
                # achieved: the rest of the horizon would hold the same value
                remaining = (horizon or self.horizon) - t - 1
                utility += remaining * now
                break
        return Trajectory(states, utility, negatives)
