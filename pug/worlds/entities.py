"""What a world declares about its entities: the types it knows, the attributes a
scenario may give each (which are required, of which kind, in which range) and those
the agent perceives. `pug check` holds scenarios to these declarations before anything
runs (pug/check/), and the registry (pug/worlds/__init__.py) keeps one per world.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from pug.errors import did_you_mean


@dataclass(frozen=True, slots=True)
class Attribute:
    """One attribute a scenario may give an entity."""

    name: str
    kind: str = "number"  # "number", "symbol" or "any" (a constant of any kind, e.g. an ^id)
    required: bool = False
    choices: tuple[str, ...] = ()  # for symbols: the values allowed
    low: float | None = None  # inclusive bounds for numbers
    high: float | None = None
    positive: bool = False  # a number > 0
    why: str = ""  # what the range means, for messages ("inside the 10 x 10 square")

    def problem(self, value: object) -> str | None:
        """What is wrong with `value` for this attribute, or None."""
        if self.kind == "number":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f"^{self.name} must be a number, not {_show(value)}"
            if self.positive and value <= 0:
                return f"^{self.name} must be positive, not {_show(value)}"
            low = self.low is not None and value < self.low
            high = self.high is not None and value > self.high
            if low or high:
                if self.low is not None and self.high is not None:
                    wanted = f"lie in [{_show(self.low)}, {_show(self.high)}]"
                else:
                    wanted = f"be at least {_show(self.low)}" if low else f"be at most {_show(self.high)}"
                return f"^{self.name} {_show(value)} is out of range: it must {wanted}{self.why}"
            return None
        if self.kind == "symbol" and self.choices and value not in self.choices:
            hint = did_you_mean(str(value), self.choices)
            return f"^{self.name} must be {' or '.join(self.choices)}, not {_show(value)}{hint}"
        return None


@dataclass(frozen=True, slots=True)
class EntityType:
    """An entity type a world knows: what a scenario may give (`attributes`) and what the
    agent perceives of it (`perceived`; attributes given but not listed there are
    perceived as given unless the world says otherwise in `hidden`)."""

    name: str
    attributes: tuple[Attribute, ...]
    derived: tuple[str, ...] = ()  # perceived attributes the world computes (^distance, ^angle)
    hidden: tuple[str, ...] = ()  # attributes given but not perceived (ground truth: ^x ^y)

    def attribute(self, name: str) -> Attribute | None:
        return next((a for a in self.attributes if a.name == name), None)

    @property
    def required(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.attributes if a.required)


@dataclass(frozen=True, slots=True)
class WorldInfo:
    """One world in the registry. `types` is None when the world takes entities of any
    type exactly as the scenario lists them (their attributes then come from the
    knowledge base: `known(kb)`). Calling it builds the world: info(scenario, kb)."""

    name: str
    make: Callable
    summary: str
    types: tuple[EntityType, ...] | None = None
    known: Callable | None = field(default=None)  # kb -> {type: attributes the knowledge mentions}
    percepts: Callable | None = field(default=None)  # (scenario, kb) -> what the agent perceives first

    def __call__(self, scenario, kb=None, **options):
        return self.make(scenario, kb, **options)

    def entity_type(self, name: str) -> EntityType | None:
        return next((t for t in self.types or () if t.name == name), None)


def _show(value: object) -> str:
    if isinstance(value, float) and value.is_integer():
        return f"{value:.1f}"
    if isinstance(value, str):
        return f"'{value}'"
    return str(value)
