"""The interface every world offers the decision cycle."""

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
    def reset(self) -> None: ...

    def perceive(self) -> Percepts:
        """What the agent sees now (fresh dicts it may keep)."""
        ...

    def act(self, controls: Controls) -> None:
        """Set control attributes for the next step."""
        ...

    def step(self) -> list[WorldEvent]:
        """Advance one cycle; report events such as collisions."""
        ...

    def truth(self) -> dict[object, dict]:
        """Ground-truth entities for the trace: id -> attributes."""
        ...

    def out_of_fuel(self) -> bool: ...


def entity_rows(entities) -> list[tuple[str, dict]]:
    """Scenario entity patterns -> (type, attribute dict with constants)."""
    from pug.beliefs import instantiate

    rows = []
    for pattern in entities:
        attrs = {slot.attr: instantiate(slot.value, {}) for slot in pattern.slots}
        rows.append((pattern.type, attrs))
    return rows
