"""The abstract syntax of .pug: frozen dataclasses, one per form and sub-form.

Every node carries its source `span` (None for generated knowledge, e.g. learned
skills: "unknown location"); spans never take part in equality, so a printed and
re-parsed tree compares equal to the original.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pug.errors import Span


def _span():
    return field(default=None, compare=False, repr=False)


# ---------------------------------------------------------------- expressions


@dataclass(frozen=True, slots=True)
class Num:
    value: float | int
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Var:
    name: str  # without the leading '?'
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Sym:
    name: str  # a constant symbol: t, target, R1, +, -, $MISMATCH
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Str:
    value: str
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Call:
    op: str  # a primitive or a user `function`
    args: tuple[Expr, ...]
    span: Span | None = _span()
    op_span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class CondClause:
    test: Expr
    value: Expr
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Cond:
    clauses: tuple[CondClause, ...]
    span: Span | None = _span()


Expr = Num | Var | Sym | Str | Call | Cond


def constant_value(e: Expr) -> object:
    """The Python value of a constant expression: a number, a symbol's name, a string."""
    if isinstance(e, Num):
        return e.value
    if isinstance(e, Sym):
        return e.name
    if isinstance(e, Str):
        return e.value
    raise TypeError(f"not a constant: {e!r}")


# ---------------------------------------------------------------- patterns


@dataclass(frozen=True, slots=True)
class Tuple:
    """A parenthesised list of terms as an attribute value: ``^id (?r ?o)``."""

    items: tuple[Expr, ...]
    span: Span | None = _span()


Value = Expr | Tuple


@dataclass(frozen=True, slots=True)
class Slot:
    attr: str  # without the leading '^'
    value: Value
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Pattern:
    """``(type ^attr value ...)``: a percept, a belief, a control or a change."""

    type: str
    slots: tuple[Slot, ...]
    span: Span | None = _span()

    def get(self, attr: str) -> Value | None:
        for slot in self.slots:
            if slot.attr == attr:
                return slot.value
        return None


@dataclass(frozen=True, slots=True)
class Not:
    pattern: Pattern
    span: Span | None = _span()


Condition = Pattern | Not


@dataclass(frozen=True, slots=True)
class Head:
    """A skill's or process's head: ``(move-to ?r ?o)``."""

    name: str
    args: tuple[Expr, ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Bind:
    var: str
    expr: Expr
    span: Span | None = _span()


# ---------------------------------------------------------------- top-level forms


@dataclass(frozen=True, slots=True)
class Include:
    path: str
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Function:
    name: str
    params: tuple[str, ...]
    body: Expr
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Control:
    """``(control robot ^move-rate :max 0.1)``: a control attribute and its bound."""

    entity: str
    attr: str
    max: float
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Concept:
    head: Pattern
    elements: tuple[Pattern, ...] = ()
    conditions: tuple[Condition, ...] = ()
    binds: tuple[Bind, ...] = ()
    veracity: Expr | None = None
    comment: str | None = field(default=None, compare=False)  # provenance, printed above
    span: Span | None = _span()

    @property
    def name(self) -> str:
        return self.head.type


@dataclass(frozen=True, slots=True)
class Skill:
    head: Head
    elements: tuple[Pattern, ...] = ()
    conditions: tuple[Condition, ...] = ()
    binds: tuple[Bind, ...] = ()
    control: tuple[Pattern, ...] = ()
    target: Condition | None = None
    comment: str | None = field(default=None, compare=False)
    span: Span | None = _span()

    @property
    def name(self) -> str:
        return self.head.name


@dataclass(frozen=True, slots=True)
class Process:
    head: Head
    elements: tuple[Pattern, ...] = ()
    conditions: tuple[Condition, ...] = ()
    binds: tuple[Bind, ...] = ()
    changes: tuple[Pattern, ...] = ()
    span: Span | None = _span()

    @property
    def name(self) -> str:
        return self.head.name


@dataclass(frozen=True, slots=True)
class Motive:
    head: Pattern
    elements: tuple[Pattern, ...] = ()
    conditions: tuple[Condition, ...] = ()
    binds: tuple[Bind, ...] = ()
    function: Expr | None = None
    type: str = "achievement"
    span: Span | None = _span()

    @property
    def name(self) -> str:
        return self.head.type


@dataclass(frozen=True, slots=True)
class Scenario:
    name: str
    world: str = "rover2d"
    entities: tuple[Pattern, ...] = ()
    goals: tuple[Condition, ...] = ()
    max_cycles: int | None = None
    threshold: float | None = None  # goal veracity that counts as achieved
    span: Span | None = _span()
    world_span: Span | None = _span()  # where the :world value is written


@dataclass(frozen=True, slots=True)
class Repeat:
    """``(COUNT PATTERN :draw (...))`` in a family: COUNT entities like PATTERN, each
    with its own draws; their ids get 1, 2, ... appended."""

    count: Expr
    entity: Pattern
    draws: tuple[Bind, ...] = ()
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Family:
    """A scenario family (pug sweep): a scenario whose values are drawn at random.

    :draw binds variables in order ((uniform lo hi), (integer lo hi), (choice a ...) or
    any expression of earlier draws); :entities and :repeat give entities whose
    attributes are expressions of them; :require lists tests an instance must pass
    (else it is drawn again); :clearance keeps every two entities with ^x ^y ^radius at
    least that far apart, surface to surface."""

    name: str
    world: str = "rover2d"
    draws: tuple[Bind, ...] = ()
    entities: tuple[Pattern, ...] = ()
    repeats: tuple[Repeat, ...] = ()
    require: tuple[Expr, ...] = ()
    clearance: float | None = None
    goals: tuple[Condition, ...] = ()
    max_cycles: int | None = None
    threshold: float | None = None
    span: Span | None = _span()
    world_span: Span | None = _span()  # where the :world value is written


Form = Include | Function | Control | Concept | Skill | Process | Motive | Scenario | Family


@dataclass(frozen=True, slots=True)
class Module:
    """One parsed file: its forms in order."""

    file: str
    forms: tuple[Form, ...]
