"""The reader: .pug text -> S-expression models with positions, plus comments.

The grammar lives in ``pug/grammars/pug.lark``; it is built once (LALR, strict) and
shared. Lark's errors are mapped to `PugError` with the offending line and column.
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources

from lark import Lark, Token, Transformer, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from pug.errors import PugError, Span
from pug.syntax.sexpr import Atom, Comment, SExpr, SList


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


def decode(data: bytes, file: str) -> str:
    """Bytes of a .pug file -> text; binary or non-UTF-8 input is a user error."""
    if b"\x00" in data:
        line = data[: data.index(b"\x00")].count(b"\n") + 1
        raise PugError(Span(file, line, 1), "file is binary, not .pug text (contains a NUL byte)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise PugError(Span(file, line, col), "file is not UTF-8 text") from None


_collector: list[list[Comment]] = []  # comment lists of the reads in progress


def _keep_comment(token: Token) -> None:
    if _collector:
        _collector[-1].append(Comment(token.line, token.column, str(token).rstrip()))


@lru_cache(maxsize=1)
def _parser() -> Lark:
    # Lark copies lexer callbacks into its lexers on first use, so the callback is one
    # stable function that appends to the innermost read's collector.
    grammar = resources.files("pug").joinpath("grammars/pug.lark").read_text(encoding="utf-8")
    return Lark(grammar, parser="lalr", strict=True, propagate_positions=True,
                lexer_callbacks={"COMMENT": _keep_comment})


def read(text: str, file: str = "<string>") -> tuple[tuple[SExpr, ...], tuple[Comment, ...]]:
    """Parse text into top-level S-expressions and the comments found in it."""
    comments: list[Comment] = []
    _collector.append(comments)
    try:
        tree = _parser().parse(text)
    except UnexpectedInput as exc:
        raise _syntax_error(exc, text, file) from None
    finally:
        _collector.pop()
    return _ToModels(file).transform(tree), tuple(comments)


def _syntax_error(exc: UnexpectedInput, text: str, file: str) -> PugError:
    line = getattr(exc, "line", None) or 1
    column = getattr(exc, "column", None) or 1
    if isinstance(exc, UnexpectedEOF) or (isinstance(exc, UnexpectedToken) and exc.token.type == "$END"):
        line, column, message = _unclosed_paren(text)
        return PugError(Span(file, line, column), message, source=text)
    if isinstance(exc, UnexpectedCharacters):
        char = text[exc.pos_in_stream] if exc.pos_in_stream < len(text) else ""
        if char.isdigit() or char in "+-.":
            message = f"bad number '{_word_at(text, exc.pos_in_stream)}'"
        elif char in "?^:":
            message = f"'{char}' must be followed by a name"
        elif char == '"':
            message = "unterminated string"
        else:
            message = f"unexpected character {char!r}"
        return PugError(Span(file, line, column), message, source=text)
    if isinstance(exc, UnexpectedToken) and exc.token.type == "RPAR":
        return PugError(Span(file, line, column), "unbalanced ')': no '(' to close", source=text)
    return PugError(Span(file, line, column), f"syntax error: unexpected {exc.token!r}", source=text)


def _word_at(text: str, pos: int) -> str:
    start = pos
    while start > 0 and text[start - 1] not in ' \t\r\n()";':
        start -= 1
    end = pos
    while end < len(text) and text[end] not in ' \t\r\n()";':
        end += 1
    return text[start:end]


def _unclosed_paren(text: str) -> tuple[int, int, str]:
    """Find the '(' left open at end of input, skipping strings and comments."""
    stack: list[tuple[int, int]] = []
    line, col, i = 1, 1, 0
    while i < len(text):
        ch = text[i]
        if ch == ";":
            while i < len(text) and text[i] != "\n":
                i += 1
            continue
        if ch == '"':
            i += 1
            col += 1
            while i < len(text) and text[i] != '"':
                if text[i] == "\\":
                    i += 1
                    col += 1
                i += 1
                col += 1
        elif ch == "(":
            stack.append((line, col))
        elif ch == ")" and stack:
            stack.pop()
        if i < len(text) and text[i] == "\n":
            line, col = line + 1, 1
        else:
            col += 1
        i += 1
    if stack:
        open_line, open_col = stack[-1]
        return open_line, open_col, "unbalanced '(': this list is never closed"
    return line, col, "unexpected end of file"
