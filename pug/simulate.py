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

from pug import scope
from pug.beliefs import Belief, BeliefState
from pug.state import Goal, Intention, StateProcessor, apply_increments, with_controls
from pug.syntax import ast

DEFAULT_HORIZON = 40
REUSE_TOLERANCE = 1e-6  # a state this close to the one predicted counts as predicted
RECENT_KEPT = 64  # trajectories kept for reuse (one per intention set rolled out)


@dataclass
class Trajectory:
    states: list[BeliefState]
    utility: float
    negatives: list[tuple[int, Belief]] = field(default_factory=list)  # (step, belief with utility < 0)
    start: BeliefState | None = field(default=None, repr=False, compare=False)  # the state it was stepped from
    tables: tuple = field(default=(), repr=False, compare=False)  # that state's belief tables then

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
        # concepts every simulated state needs: what motives value and test, what
        # processes test; each intention set adds its skills' conditions and targets
        kb = processor.kb
        self._always = heads | {_type(c) for m in kb.motives for c in m.conditions}
        self._always |= {_type(c) for p in kb.processes.values() for c in p.conditions}
        self._needs: dict[tuple, tuple] = {}
        self._recent: dict[tuple, Trajectory] = {}  # the last trajectory of each intention set
        self.reused = 0  # rollouts that reused the last one, shifted by a step
        self.again = 0  # rollouts asked again from the same state, answered by the last
        self.composed = 0  # steps not done by the layout's advance code (its layout had none)

    def needs(self, intentions: Sequence[Intention], goals: Sequence[Goal] = ()) -> tuple[frozenset[str], frozenset]:
        """What a rollout of these intentions reads: the concepts — the motives' and
        processes' (above) at every id; the goals' and each intention's target at their
        own ids; each intention's conditions at the ids its look-ups test (at every id
        when it has none, `CSkill.lookups`) — closed under dependencies, and the
        (concept, ids) pairs of those read at some ids only, inferred there only
        (`Inference.read_at`, `Inference.infer`'s `restrict`). The planner's judgement
        reads nothing else of a simulated state: its goals' and targets' veracity at
        their ids and the motives' beliefs, all of them."""
        key = (tuple(intentions), tuple(goals))
        out = self._needs.get(key)
        if out is None:
            concepts = self.processor.kb.concepts
            whole = set(self._always)
            at: dict[str, set] = {}
            reads = [(g.predicate, g.id) for g in goals]
            for i in intentions:
                cskill = self.processor.skills[i.skill]
                reads.append((i.target.predicate, i.target.id))
                plan = cskill.lookups(i)
                if plan is None:
                    whole |= {_type(c) for c in cskill.skill.conditions}
                else:
                    reads.extend((predicate, ident) for predicate, ident, _negated in plan)
            for predicate, ident in reads:
                at.setdefault(predicate, set()).add(ident)
            out = self._needs[key] = self.inference.read_at(
                {n for n in whole if n in concepts}, {n: ids for n, ids in at.items() if n in concepts}
            )
        return out

    def step(self, state: BeliefState, intentions: Sequence[Intention], needs: tuple | None = None) -> BeliefState:
        """The predicted next belief state under these intentions (with `needs`, only
        what `needs()` says is inferred)."""
        active = [i for i in intentions if self.processor.skills[i.skill].affordance(i, state) > 0.0]
        controls = self.processor.controls(active, state)
        self.states_simulated += 1
        layer = state.layer
        if layer is not None and layer.owner is self.inference and layer.advance is not None:
            # the layout's own code does all three steps below at once
            nxt = layer.advance(state.percepts, state.beliefs, controls)
            if nxt is not None:
                return self._infer(nxt, needs)
        self.composed += 1
        percepts = with_controls(state.percepts, controls, self.control_attrs)
        increments = self.processor.predict(BeliefState(percepts, state.beliefs, state.layer))
        return self._infer(apply_increments(percepts, increments), needs)

    def _infer(self, percepts, needs: tuple | None) -> BeliefState:
        return self.inference.infer(percepts) if needs is None else self.inference.infer(percepts, *needs)

    def rollout(
        self,
        state: BeliefState,
        intentions: Sequence[Intention],
        goals: Sequence[Goal] = (),
        threshold: float = 1.0,
        horizon: int | None = None,
    ) -> Trajectory:
        """Simulate these intentions from `state` for the horizon (or until the goals
        are achieved). When the same intentions were rolled out last time from a state
        whose first predicted successor is, to REUSE_TOLERANCE, this `state` (the world
        did what the model said), that trajectory is shifted by one step and only its
        new last state is simulated: planning does not repeat itself while the robot
        follows its own predictions. The same intentions asked again from the very
        same state with the same belief tables (`Inference.complete` fills a state in
        place) get the trajectory they got, which stepping again would rebuild state
        for state."""
        h = horizon or self.horizon
        key = (tuple(intentions), tuple(goals), threshold, h)
        needs = self.needs(intentions, goals)
        achieved = (lambda s: all(g.veracity(s) >= threshold for g in goals)) if goals else (lambda s: False)
        states: list[BeliefState] = []
        done = False  # the last state achieves the goals (the rollout stops at the first)
        last = self._recent.pop(key, None)
        reusable = last is not None and bool(last.states) and self.predicted(state, last.states[0])
        if last is not None and last.start is state and not reusable and _same_tables(last.tables, state):
            # the same intentions from this very state again (a candidate the search
            # judged, ranked again by the veto): stepping anew gives the same states
            self.again += 1
            self._recent[key] = last
            return last
        if reusable:
            self.reused += 1
            for s in last.states[1:]:
                states.append(s)
                if achieved(s):
                    done = True
                    break
        current = states[-1] if states else state
        while len(states) < h and not done:
            current = self.step(current, intentions, needs)
            states.append(current)
            done = achieved(current)
        trajectory = self._judge(states, h, done)
        if not reusable:  # (a shifted one is the prediction's to a tolerance, not this state's)
            trajectory.start, trajectory.tables = state, tuple(state.beliefs.values())
        self._recent[key] = trajectory
        if len(self._recent) > RECENT_KEPT:
            self._recent.pop(next(iter(self._recent)))
        return trajectory

    def _judge(self, states: list[BeliefState], h: int, done: bool) -> Trajectory:
        """Sum the utilities along the states; when the last achieves the goals (`done`),
        its value holds to the horizon."""
        utility = 0.0
        negatives: list[tuple[int, Belief]] = []
        for t, current in enumerate(states):
            valued = current.valued
            if valued is None:  # a reused state is judged again: find its valued beliefs once
                beliefs = current.beliefs
                valued = current.valued = [
                    b for name in self.valued for b in beliefs.get(name, {}).values() if b.utility
                ]
            now = 0.0
            for b in valued:
                utility += b.utility
                now += b.utility
                if b.utility < 0.0:
                    negatives.append((t, b))
        if done:  # achieved: the rest of the horizon would hold the same value
            utility += (h - len(states)) * now
        return Trajectory(states, utility, negatives)

    def predicted(self, a: BeliefState, b: BeliefState) -> bool:
        """Whether `a` is the state `b` predicted: the same entities with every dynamic
        attribute within REUSE_TOLERANCE."""
        dynamic = self.inference.dynamic
        pa, pb = a.percepts, b.percepts
        if pa.keys() != pb.keys():
            return False
        for etype, rows in pa.items():
            other = pb[etype]
            if len(rows) != len(other):
                return False
            for ra, rb in zip(rows, other, strict=True):
                if ra is rb:
                    continue
                if ra.keys() != rb.keys():
                    return False
                for attr, va in ra.items():
                    vb = rb[attr]
                    if va is vb:
                        continue
                    if attr in dynamic and va.__class__ is float and vb.__class__ is float:
                        if abs(va - vb) > REUSE_TOLERANCE:
                            return False
                    elif va != vb:
                        return False
        return True


def _type(condition: ast.Condition) -> str:
    return scope.condition_pattern(condition).type


def _same_tables(tables: tuple, state: BeliefState) -> bool:
    """Whether `state` holds exactly these belief tables, in this order."""
    now = state.beliefs
    return len(tables) == len(now) and all(a is b for a, b in zip(tables, now.values(), strict=True))
