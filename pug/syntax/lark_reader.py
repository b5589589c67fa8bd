"""The reference reader: the grammar ``grammars/pug.lark`` run by Lark (LALR, strict).

`pug.syntax.reader` is what pug uses: it compiles the same grammar's terminals into one
scanner and is much faster. This module is the yardstick the test suite holds it to
(same models, spans and comments on generated text) and shows that the grammar is
LALR(1) and free of terminal collisions (strict mode).
"""

from __future__ import annotations

from functools import lru_cache

from lark import Lark, Token, Transformer, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from pug.errors import PugError, Span
from pug.syntax.reader import bad_token_message, grammar_text
from pug.syntax.sexpr import Atom, Comment, SExpr, SList


@lru_cache(maxsize=1)
def parser() -> Lark:
    return Lark(
        grammar_text(),
        parser="lalr",
        strict=True,
        propagate_positions=True,
        lexer_callbacks={"COMMENT": _keep_comment},
    )


def _span(file: str, meta) -> Span:
    return Span(file, meta.line, meta.column, meta.end_line, meta.end_column)


class _ToModels(Transformer):
    """Lark tree -> Atom/SList, keeping each node's position."""

    def __init__(self, file: str) -> None:
        super().__init__()
        self.file = file

    def _atom(self, kind: str, token: Token) -> Atom:
        return Atom(kind, str(token), Span(self.file, token.line, token.column, token.end_line, token.end_column))

    def number(self, children):
        return self._atom("number", children[0])

    def string(self, children):
        return self._atom("string", children[0])

    def variable(self, children):
        return self._atom("variable", children[0])

    def attribute(self, children):
        return self._atom("attribute", children[0])

    def keyword(self, children):
        return self._atom("keyword", children[0])

    def symbol(self, children):
        return self._atom("symbol", children[0])

    @v_args(meta=True)
    def list(self, meta, children):
        return SList(tuple(children), _span(self.file, meta))

    def start(self, children):
        return tuple(children)


_collector: list[list[Comment]] = []  # comment lists of the reads in progress


def _keep_comment(token: Token) -> None:
    # Lark copies lexer callbacks into its lexers on first use, so the callback is one
    # stable function that appends to the innermost read's collector.
    if _collector:
        _collector[-1].append(Comment(token.line, token.column, str(token).rstrip()))


def read_lark(text: str, file: str = "<string>") -> tuple[tuple[SExpr, ...], tuple[Comment, ...]]:
    """Top-level S-expressions and comments of `text`; raises the first syntax error."""
    comments: list[Comment] = []
    _collector.append(comments)
    try:
        tree = parser().parse(text)
    except UnexpectedInput as exc:
        raise _syntax_error(exc, text, file) from None
    finally:
        _collector.pop()
    return _ToModels(file).transform(tree), tuple(comments)


def _syntax_error(exc: UnexpectedInput, text: str, file: str) -> PugError:
    line = getattr(exc, "line", None) or 1
    column = getattr(exc, "column", None) or 1
    if isinstance(exc, UnexpectedEOF) or (isinstance(exc, UnexpectedToken) and exc.token.type == "$END"):
        return PugError(Span(file, line, column), "unbalanced '(': a list is never closed", source=text)
    if isinstance(exc, UnexpectedCharacters):
        return PugError(Span(file, line, column), bad_token_message(text, exc.pos_in_stream), source=text)
    if isinstance(exc, UnexpectedToken) and exc.token.type == "RPAR":
        return PugError(Span(file, line, column), "unbalanced ')': no '(' to close", source=text)
    return PugError(Span(file, line, column), f"syntax error: unexpected {exc.token!r}", source=text)
