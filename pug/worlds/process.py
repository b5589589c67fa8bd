"""process: a world whose true dynamics are the knowledge base's own processes.

Entities are exactly as the scenario lists them, and the agent perceives them as they
are. Each step sets the commanded control attributes (uncommanded ones fall to zero),
matches every process against the entities (and beliefs, for processes with
conditions), and adds the summed increments. A domain written only in .pug runs here
with no Python added.
"""

from __future__ import annotations

import copy

from pug.beliefs import Inference, Percepts
from pug.state import Controls, StateProcessor, apply_increments, with_controls
from pug.worlds.base import WorldEvent, entity_rows


class ProcessWorld:
    def __init__(self, scenario, kb) -> None:
        self.scenario = scenario
        self.kb = kb
        self.inference = Inference(kb)
        self.dynamics = StateProcessor(kb, self.inference)
        self.control_attrs = kb.control_attrs()
        self.reset()

    def reset(self) -> None:
        self.entities: Percepts = {}
        for etype, attrs in entity_rows(self.scenario.entities):
            for a in self.control_attrs:
                if (etype, a) in self.kb.controls:
                    attrs.setdefault(a, 0.0)
            self.entities.setdefault(etype, []).append(attrs)
        self.controls: Controls = {}

    def perceive(self) -> Percepts:
        return copy.deepcopy(self.entities)

    def act(self, controls: Controls) -> None:
        self.controls = dict(controls)

    def step(self) -> list[WorldEvent]:
        current = with_controls(self.entities, self.controls, self.control_attrs)
        state = self.inference.infer(current) if any(p.conditions for p in self.dynamics.processes) \
            else _bare(current)
        self.entities = apply_increments(current, self.dynamics.predict(state))
        return []

    def truth(self) -> dict[object, dict]:
        out = {}
        for rows in self.entities.values():
            for e in rows:
                out[e.get("id")] = {k: v for k, v in e.items() if k != "id"}
        return out

    def out_of_fuel(self) -> bool:
        return False


def _bare(percepts: Percepts):
    from pug.beliefs import BeliefState

    return BeliefState(percepts)
