"""process: a world whose true dynamics are the knowledge base's own processes.

Entities are exactly as the scenario lists them, and the agent perceives them as they
are (every attribute, including the current control values). A domain written only in
.pug runs here with no Python added.

Each step:

1. every control attribute the knowledge base declares with `(control TYPE ^ATTR :max M)`
   is set on the entities that have it (or are commanded): the commanded value clamped
   to [-M, M], or 0 when nothing commands it this cycle;
2. every process is matched against the entities (and, for processes with :conditions,
   the beliefs inferred from them), and its :changes give increments;
3. increments to one attribute add up, and x' = x + the sum (CONTRACT §3).

An entity whose type has a declared control but lacks the attribute starts with it at 0.
The run is "out of fuel" when some entity has a ^fuel attribute and every ^fuel is <= 0.

`history` holds the ground truth before the first step and after each one (as in
rover2d), so `history[k]` is the state the agent saw on cycle k.
"""

from __future__ import annotations

import copy

from pug.beliefs import BeliefState, Inference, Percepts
from pug.state import Controls, StateProcessor, apply_increments, with_controls
from pug.worlds.base import WorldEvent, entity_rows
from pug.worlds.entities import WorldInfo


class ProcessWorld:
    can_collide = False  # no geometry: the console leaves the collisions row out

    def __init__(self, scenario, kb) -> None:
        self.scenario = scenario
        self.kb = kb
        self._compile()
        self.reset()

    def _compile(self) -> None:
        self.inference = Inference(self.kb)
        self.dynamics = StateProcessor(self.kb, self.inference)
        self.control_attrs = self.kb.control_attrs()
        self.limits = {key: c.max for key, c in self.kb.controls.items()}  # (type, attr) -> max
        self.needs_beliefs = any(p.conditions for p in self.dynamics.processes)
        self.version = self.kb.version

    def reset(self) -> None:
        self.entities: Percepts = initial_entities(self.scenario, self.kb)
        self.types: dict[object, str] = {e.get("id"): etype for etype, rows in self.entities.items() for e in rows}
        self.controls: Controls = {}
        self.history: list[dict] = [self.truth()]

    def perceive(self) -> Percepts:
        return copy.deepcopy(self.entities)

    def act(self, controls: Controls) -> None:
        """Commanded controls for the next step, clamped to their declared maxima."""
        out: Controls = {}
        for (ident, attr), value in controls.items():
            m = self.limits.get((self.types.get(ident), attr))
            value = float(value)
            out[(ident, attr)] = value if m is None else max(-m, min(m, value))
        self.controls = out

    def step(self) -> list[WorldEvent]:
        if self.kb.version != self.version:  # learned knowledge: concepts processes may test
            self._compile()
        current = with_controls(self.entities, self.controls, self.control_attrs)
        state = self.inference.infer(current) if self.needs_beliefs else BeliefState(current)
        self.entities = apply_increments(current, self.dynamics.predict(state))
        self.history.append(self.truth())
        return []

    def truth(self) -> dict[object, dict]:
        out = {}
        for rows in self.entities.values():
            for e in rows:
                out[e.get("id")] = {k: v for k, v in e.items() if k != "id"}
        return out

    def out_of_fuel(self) -> bool:
        fuels = [e["fuel"] for rows in self.entities.values() for e in rows if isinstance(e.get("fuel"), (int, float))]
        return bool(fuels) and all(f <= 0.0 for f in fuels)


def initial_entities(scenario, kb) -> Percepts:
    """The entities as the scenario lists them, each declared control attribute of its
    type added at 0: the first state, and what the agent perceives of it."""
    entities: Percepts = {}
    for etype, attrs in entity_rows(scenario.entities):
        for etype2, attr in kb.controls:
            if etype2 == etype:
                attrs.setdefault(attr, 0.0)
        entities.setdefault(etype, []).append(attrs)
    return entities


def known_attributes(kb) -> dict[str, set[str]]:
    """Entity type -> the attributes some knowledge mentions for it: in :elements,
    :conditions on entity types, :control, :changes and control declarations. The process
    world takes any entity; these are what its knowledge can see of them."""
    out: dict[str, set[str]] = {}
    for etype, attr in kb.controls:
        out.setdefault(etype, set()).add(attr)
    forms = [*kb.concepts.values(), *kb.skills.values(), *kb.processes.values(), *kb.motives]
    for form in forms:
        patterns = [*form.elements, *getattr(form, "control", ()), *getattr(form, "changes", ())]
        patterns += [c.pattern if hasattr(c, "pattern") else c for c in form.conditions]
        for p in patterns:
            if p.type not in kb.concepts:
                out.setdefault(p.type, set()).update(slot.attr for slot in p.slots)
    return out


WORLD = WorldInfo(
    "process",
    ProcessWorld,
    "the knowledge base's own processes are the dynamics; entities exactly as listed",
    None,
    known=known_attributes,
    percepts=initial_entities,
)
