"""S-expression models: what the reader produces before forms are given meaning.

Kept apart from the AST (as Hy keeps reader models apart from its compiler) so the
formatter can lay out any text, even text the builder would reject, with its comments.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pug.errors import Span

ATOM_KINDS = ("number", "string", "variable", "attribute", "keyword", "symbol")


@dataclass(frozen=True, slots=True)
class Atom:
    """One token: `kind` is one of ATOM_KINDS, `text` is exactly as written."""

    kind: str
    text: str
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class SList:
    items: tuple[Atom | SList, ...]
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Comment:
    line: int
    column: int
    text: str  # including the leading ';'


SExpr = Atom | SList
