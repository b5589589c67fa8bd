"""The one table of forms and fields: what each top-level form is called, what its head
is, which fields it takes (in the order `pug fmt` prints them), which it requires, how
each field's value is read and printed, and which table of the knowledge base holds it.

The builder (pug/syntax/builder.py), the printer (pug/syntax/printer.py), the checker's
dispatch (pug/check/) and the knowledge base (pug/memory.py) all read this table, so
adding a field is one line here plus, where it means something new, the code that
gives it meaning. docs/language.md documents every form and field listed here (a test
holds it to that).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from operator import attrgetter

from pug.syntax import ast

# How a field's value is read (builder) and written (printer):
#   patterns    list of patterns matched against percepts: ((robot ^id ?r) ...)
#   actions     list of patterns whose values are expressions (:control, :changes, a family's :entities)
#   entities    list of patterns of constants (a scenario's :entities)
#   conditions  list of patterns or (not pattern)
#   binds       ((?var expression) ...)
#   expr        one expression
#   exprs       list of expressions
#   target      one condition; Table 1 (b)'s extra parentheses ((robot-at ...)) accepted
#   choice      a symbol among Field.choices
#   world       a symbol naming a world (checked against the worlds registry)
#   count       a positive integer
#   fraction    a number in (0, 1]
#   number      a number
#   positive    a number > 0
#   repeats     a family's ((COUNT PATTERN :draw (...)) ...)
KINDS = frozenset(
    (
        "patterns",
        "actions",
        "entities",
        "conditions",
        "binds",
        "expr",
        "exprs",
        "target",
        "choice",
        "world",
        "count",
        "fraction",
        "number",
        "positive",
        "repeats",
    )
)


@dataclass(frozen=True, slots=True)
class Field:
    keyword: str  # as written: ":elements"
    attr: str  # the AST node's attribute
    kind: str  # one of KINDS
    required: bool = False
    always: bool = False  # the printer writes it even when empty
    choices: tuple[str, ...] = ()  # for kind "choice"
    nonempty: str = ""  # a list that may not be empty: what it must hold, for the message

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown field kind {self.kind!r}")


@dataclass(frozen=True, slots=True)
class Form:
    keyword: str  # "concept"
    node: type  # its AST class
    head: str  # "pattern" (a concept's), "head" ((name ?arg ...)), "name" (a symbol), or "custom"
    fields: tuple[Field, ...] = ()
    example: str = ""  # a head (or, for "name", a whole form) to show in messages
    table: str | None = None  # the KnowledgeBase attribute holding these forms
    key: Callable[[object], object] = field(default=attrgetter("name"))  # their key in that table

    @property
    def allowed(self) -> tuple[str, ...]:
        return tuple(f.keyword for f in self.fields)

    @property
    def required(self) -> tuple[str, ...]:
        return tuple(f.keyword for f in self.fields if f.required)

    def field(self, keyword: str) -> Field | None:
        return next((f for f in self.fields if f.keyword == keyword), None)


_ELEMENTS = Field(":elements", "elements", "patterns")
_CONDITIONS = Field(":conditions", "conditions", "conditions")
_BINDS = Field(":binds", "binds", "binds")
_WORLD = Field(":world", "world", "world", always=True)
# no goals would be "achieved" before the first cycle: a run that tests nothing
_GOALS = Field(
    ":goals", "goals", "conditions", required=True, always=True, nonempty="one goal, e.g. ((robot-at ^id (R1 O1)))"
)
_MAX_CYCLES = Field(":max-cycles", "max_cycles", "count")
_THRESHOLD = Field(":threshold", "threshold", "fraction")

FORMS: dict[str, Form] = {
    f.keyword: f
    for f in (
        Form("include", ast.Include, "custom", key=attrgetter("path")),
        Form("function", ast.Function, "custom", table="functions"),
        Form(
            "control",
            ast.Control,
            "custom",
            (Field(":max", "max", "positive", required=True),),
            table="controls",
            key=lambda c: (c.entity, c.attr),
        ),
        Form(
            "concept",
            ast.Concept,
            "pattern",
            (_ELEMENTS, _CONDITIONS, _BINDS, Field(":veracity", "veracity", "expr")),
            "(robot-at ^id (?r ?o))",
            table="concepts",
        ),
        Form(
            "skill",
            ast.Skill,
            "head",
            (
                _ELEMENTS,
                _CONDITIONS,
                _BINDS,
                Field(":control", "control", "actions", required=True),
                Field(":target", "target", "target", required=True),
            ),
            "(move-to ?r ?o)",
            table="skills",
        ),
        Form(
            "process",
            ast.Process,
            "head",
            (_ELEMENTS, _CONDITIONS, _BINDS, Field(":changes", "changes", "actions", required=True, always=True)),
            "(move-wrt-object ?r ?o)",
            table="processes",
        ),
        Form(
            "motive",
            ast.Motive,
            "pattern",
            (
                _ELEMENTS,
                _CONDITIONS,
                _BINDS,
                Field(":function", "function", "expr", required=True),
                Field(":type", "type", "choice", always=True, choices=("achievement", "maintenance")),
            ),
            "(robot-at ^id (?r ?o))",
            table="motives",
            key=attrgetter("head"),
        ),
        Form(
            "scenario",
            ast.Scenario,
            "name",
            (
                _WORLD,
                Field(":entities", "entities", "entities", required=True, always=True),
                _GOALS,
                _MAX_CYCLES,
                _THRESHOLD,
            ),
            "(scenario approach :world rover2d ...)",
            table="scenarios",
        ),
        Form(
            "family",
            ast.Family,
            "name",
            (
                _WORLD,
                Field(":draw", "draws", "binds"),
                Field(":entities", "entities", "actions", required=True, always=True),
                Field(":repeat", "repeats", "repeats"),
                Field(":require", "require", "exprs"),
                Field(":clearance", "clearance", "number"),
                _GOALS,
                _MAX_CYCLES,
                _THRESHOLD,
            ),
            "(family approach :draw (...) :entities (...) ...)",
            table="families",
        ),
    )
}

FORM_KEYWORDS = tuple(FORMS)

#: a family's (COUNT PATTERN :draw (...)): not a top-level form, but read like one's fields
REPEAT = Form("repeat", ast.Repeat, "custom", (Field(":draw", "draws", "binds"),))

#: the knowledge base's tables, in the order forms are listed above
TABLES = tuple(f.table for f in FORMS.values() if f.table)


def form_of(node: object) -> Form | None:
    """The table entry of an AST form."""
    return _BY_NODE.get(type(node))


_BY_NODE = {f.node: f for f in FORMS.values()}
