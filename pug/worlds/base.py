"""The interface every world offers the decision cycle (pug.World for users' worlds)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from pug.beliefs import Percepts
from pug.state import Controls


@dataclass(frozen=True, slots=True)
class WorldEvent:
    kind: str  # "collision"
    entities: tuple


class World(Protocol):
    """What a world offers the decision cycle; `pug.World` for worlds written in Python.

    A world must have perceive(), act() and step(); reset() and truth() are optional
    (rover2d and process also have out_of_fuel() and `history`). A user's world may
    subclass this protocol to inherit the optional methods' defaults, or simply have the
    methods (it is checked by shape, not by type).
    """

    def perceive(self) -> Percepts:
        """What the agent sees now: {entity type: [{"id": ..., attribute: value, ...}]}.
        Return fresh dicts; the agent may keep them."""
        ...

    def act(self, controls: Controls) -> None:
        """The controls for the next step, {(entity id, attribute): value}. A declared
        control the agent does not command this cycle is absent (treat it as 0)."""
        ...

    def step(self) -> list[WorldEvent] | None:
        """Advance one cycle; may return events such as collisions."""
        ...

    def reset(self) -> None:
        """Optional: back to the initial state (a new episode). pug.Agent.reset() calls
        it; an agent is built on the world as it is."""

    def truth(self) -> dict[object, dict] | None:
        """Optional: ground-truth entities for the trace, id -> attributes. Without it
        (None), the trace shows what the agent perceived."""
        return None


def entity_rows(entities) -> list[tuple[str, dict]]:
    """Scenario entity patterns -> (type, attribute dict with constants)."""
    from pug.beliefs import instantiate

    rows = []
    for pattern in entities:
        attrs = {slot.attr: instantiate(slot.value, {}) for slot in pattern.slots}
        rows.append((pattern.type, attrs))
    return rows
