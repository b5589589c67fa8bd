"""The reader: .pug text -> S-expression models with positions, plus comments.

The syntax is defined once, by ``grammars/pug.lark``, and Lark reads it: an LALR(1)
parser in strict mode (no two terminals can match the same text), built once per
process (and its analysis cached on disk by Lark), with an inline transformer, so no
parse tree is built: each list becomes an `SList` as the parser reduces it, its atoms
made from the tokens, positions taken from the tokens themselves (no
``propagate_positions``).

Reading recovers from syntax errors at top-level form boundaries, so `pug check`
reports every error of a file in one run: a top-level form holding a bad token is left
out (and remembered in `dropped`, so later checks do not report its name as undefined);
an unbalanced ')' at the top level is skipped; a list never closed is reported where it
opens, and then a '(' at column 1 followed by a form keyword is taken as the start of
the next form (the form before it is the one never closed). `read` keeps the simple
contract: it raises the first error.
"""

from __future__ import annotations

import re
import threading
from dataclasses import dataclass, field
from functools import lru_cache

from lark import Lark, Token, Transformer
from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken
from lark.utils import TextSlice

from pug.errors import PugError, Span
from pug.resources import bundled
from pug.syntax.forms import FORM_KEYWORDS
from pug.syntax.sexpr import Atom, Comment, SExpr, SList

UNCLOSED = "unbalanced '(': this list is never closed"
_DELIMITERS = frozenset(' \t\f\r\n()";')

# grammar terminal -> atom kind
_KINDS = {
    "NUMBER": "number",
    "STRING": "string",
    "VARIABLE": "variable",
    "ATTRIBUTE": "attribute",
    "KEYWORD": "keyword",
    "SYMBOL": "symbol",
}

# After a list left open, the next form starts at a '(' in column 1 followed by a form
# keyword. Strings end on their line and comments run to it, so a line's first character
# is never inside either: this finds real parentheses only.
_KEYWORDS = "|".join(map(re.escape, FORM_KEYWORDS))
_FORM_START = re.compile(rf"^\((?:{_KEYWORDS})(?=[\s()\";]|$)", re.MULTILINE)


def decode(data: bytes, file: str) -> str:
    """Bytes of a .pug file -> text; binary or non-UTF-8 input is a user error."""
    if b"\x00" in data:
        at = data.index(b"\x00")
        line, col = data[:at].count(b"\n") + 1, _column(data, at)
        # source="": the line is not echoed, so no binary garbage reaches the terminal
        raise PugError(Span(file, line, col), "file is binary, not .pug text (it holds a NUL byte)", source="")
    if data.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte-order mark is harmless; drop it
        data = data[3:]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        shown = data.decode("utf-8", errors="replace")
        raise PugError(Span(file, line, _column(data, exc.start)), "file is not UTF-8 text", source=shown) from None


def _column(data: bytes, at: int) -> int:
    """The column (in characters, from 1) of byte offset `at`."""
    start = data.rfind(b"\n", 0, at) + 1
    return len(data[start:at].decode("utf-8", errors="replace")) + 1


# ---------------------------------------------------------------- the parser


def grammar_text() -> str:
    return bundled("grammars/pug.lark").read_text(encoding="utf-8")


class _Build(Transformer):
    """Called by the parser at each reduction (Lark's inline transformer): tokens -> atoms,
    lists -> SList, with spans in the file being read."""

    __visit_tokens__ = False  # atoms are made in `list`, not by a callback per token

    def __init__(self) -> None:
        super().__init__()
        self.file = "<string>"

    def open(self, children):
        # [LPAR] starts a list; [the list so far, item] adds an item to it
        if len(children) == 1:
            return children
        acc, item = children
        if item.__class__ is not SList:
            item = Atom(
                _KINDS[item.type], item.value, Span(self.file, item.line, item.column, item.end_line, item.end_column)
            )
        acc.append(item)
        return acc

    def list(self, children):
        acc, rpar = children
        lpar = acc[0]
        return SList(tuple(acc[1:]), Span(self.file, lpar.line, lpar.column, rpar.end_line, rpar.end_column))

    def start(self, children):
        return tuple(c if c.__class__ is SList else _atom(c) for c in children)


_build = _Build()
_lock = threading.Lock()  # one read at a time uses the shared transformer and collector
_comments: list[Comment] = []  # the comments of the read in progress


def _keep_comment(token: Token) -> None:
    _comments.append(Comment(token.line, token.column, token.value.rstrip()))


@lru_cache(maxsize=1)
def parser() -> Lark:
    """The one parser, built once per process; Lark caches its grammar analysis on disk."""
    return Lark(
        grammar_text(),
        parser="lalr",
        lexer="basic",
        strict=True,
        transformer=_build,
        lexer_callbacks={"COMMENT": _keep_comment},
        cache=True,
    )


# ---------------------------------------------------------------- reading


@dataclass
class ReadResult:
    """Everything read from one text: the forms that read cleanly, comments, errors, and
    the top-level forms dropped because of a syntax error (partially read)."""

    items: tuple[SExpr, ...]
    comments: tuple[Comment, ...]
    errors: list[PugError] = field(default_factory=list)
    dropped: list[SList] = field(default_factory=list)


def read(text: str, file: str = "<string>") -> tuple[tuple[SExpr, ...], tuple[Comment, ...]]:
    """Parse text into top-level S-expressions and the comments found in it; raises the
    first syntax error."""
    result = read_all(text, file)
    if result.errors:
        raise result.errors[0]
    return result.items, result.comments


def read_all(text: str, file: str = "<string>") -> ReadResult:
    """Parse text, recovering from syntax errors at top-level form boundaries."""
    with _lock:
        _build.file = file
        _comments.clear()
        try:
            return _Reading(text, file).run()
        finally:
            _comments.clear()


class _Reading:
    def __init__(self, text: str, file: str) -> None:
        self.text = text
        self.file = file
        self.items: list[SExpr] = []
        self.errors: list[PugError] = []
        self.dropped: list[SList] = []
        self.comments: list[Comment] = []
        self.broken: set[tuple[int, int]] = set()  # (line, column) of top-level forms with a bad token

    def error(self, line: int, column: int, message: str) -> None:
        self.errors.append(PugError(Span(self.file, line, column), message, source=self.text))

    def run(self) -> ReadResult:
        start: int | None = 0
        while start is not None:
            start = self.read_from(start)
        items = []
        for node in self.items:
            if node.__class__ is SList and (node.span.line, node.span.column) in self.broken:
                self.dropped.append(node)
            else:
                items.append(node)
        self.errors.sort(key=lambda e: (e.span.line, e.span.column))
        self.dropped.sort(key=lambda n: (n.span.line, n.span.column))
        return ReadResult(tuple(items), tuple(self.comments), self.errors, self.dropped)

    def read_from(self, start: int) -> int | None:
        """Read from character `start` to the end; returns where to go on reading when a
        list was left open and a later form start was found, else None."""
        before = len(_comments)
        try:
            self.items.extend(parser().parse(TextSlice(self.text, start, len(self.text)), on_error=self.on_error))
            self.comments.extend(_comments[before:])
            return None
        except UnexpectedToken as exc:  # the end of the text inside a list (on_error gave up)
            complete, opened = _unwind(exc.state.value_stack)
        self.items.extend(complete)
        top = opened[0][0]
        match = _FORM_START.search(self.text, top.start_pos + 1)
        if match is None:
            self.comments.extend(_comments[before:])
            if (top.line, top.column) not in self.broken:
                lpar = opened[-1][0]
                self.error(lpar.line, lpar.column, UNCLOSED)
            self.dropped.append(_close(opened, self.file))
            return None
        split = match.start()
        at = (self.text.count("\n", 0, split) + 1, 1)  # the split's (line, column): column 1
        # What was read past `split` belongs to the next forms and is read again from there.
        self.comments.extend(c for c in _comments[before:] if (c.line, c.column) < at)
        self.errors = [e for e in self.errors if (e.span.line, e.span.column) < at]
        del _comments[before:]
        # The form never closed runs up to `split`; read it alone to see which of its lists
        # is still open there (that is the one to report) and to keep what it holds.
        try:
            parser().parse(TextSlice(self.text, top.start_pos, split), on_error=_skip_bad_tokens(self.text))
        except UnexpectedToken as exc:
            _, opened = _unwind(exc.state.value_stack)
        del _comments[before:]
        if (top.line, top.column) not in self.broken:
            lpar = opened[-1][0]
            self.error(lpar.line, lpar.column, UNCLOSED)
        self.dropped.append(_close(opened, self.file))
        return split

    def on_error(self, exc: UnexpectedInput) -> bool:
        """Lark's error hook: True resumes parsing after the mistake."""
        if isinstance(exc, UnexpectedCharacters):
            self.error(exc.line, exc.column, bad_token_message(self.text, exc.pos_in_stream))
            opened = _opened(exc.interactive_parser.parser_state.value_stack)
            if opened:
                self.broken.add((opened[0].line, opened[0].column))
            _skip_word(exc, self.text)
            return True
        if isinstance(exc, UnexpectedToken) and exc.token.type == "RPAR":
            self.error(exc.token.line, exc.token.column, "unbalanced ')': no '(' to close")
            return True
        return False  # the end of the text inside a list: read_from takes over


def _skip_bad_tokens(text: str):
    def on_error(exc: UnexpectedInput) -> bool:
        if isinstance(exc, UnexpectedCharacters):
            _skip_word(exc, text)
            return True
        return False

    return on_error


def _skip_word(exc: UnexpectedCharacters, text: str) -> None:
    """Go on reading after the bad word (for a bad string: at the end of its line), so
    its rest is not read as more tokens."""
    exc.interactive_parser.lexer_thread.state.line_ctr.feed(
        text[exc.pos_in_stream : _word_end(text, exc.pos_in_stream)]
    )


def _is_lpar(value) -> bool:
    return value.__class__ is Token and value.type == "LPAR"


def _opened(stack: list) -> list[Token]:
    """The '(' of the lists open on a parser's value stack, outermost first."""
    return [v[0] if v.__class__ is list else v for v in stack if v.__class__ is list or _is_lpar(v)]


def _unwind(stack: list) -> tuple[list[SExpr], list[tuple[Token, list]]]:
    """A parser's value stack -> the complete top-level items before the first open list,
    and the open lists, outermost first, each as (its '(' token, its items so far)."""
    complete: list[SExpr] = []
    opened: list[tuple[Token, list]] = []
    for value in stack:
        if value.__class__ is list:  # an open list being read: [LPAR, item, ...]
            opened.append((value[0], value[1:]))
        elif _is_lpar(value):  # a '(' just read
            opened.append((value, []))
        else:  # a finished item (Lark's intermediate `_item*` node of the top level holds several)
            values = value.children if getattr(value, "data", "").startswith("_") else [value]
            target = opened[-1][1] if opened else complete
            target.extend(v if v.__class__ is SList else _atom(v) for v in values)
    return complete, opened


def _atom(token: Token) -> SExpr:
    return Atom(
        _KINDS[token.type], token.value, Span(_build.file, token.line, token.column, token.end_line, token.end_column)
    )


def _close(opened: list[tuple[Token, list]], file: str) -> SList:
    """Close every open list (for a dropped form); returns the outermost, partly read."""
    node = None
    for lpar, items in reversed(opened):
        if node is not None:
            items.append(node)
        node = SList(tuple(items), Span(file, lpar.line, lpar.column))
    return node


def bad_token_message(text: str, at: int) -> str:
    char = text[at]
    if char.isdigit() or char in "+-.":
        return f"bad number '{_word_at(text, at)}'"
    if char in "?^:":
        return f"'{char}' must be followed by a name"
    if char == '"':
        return "unterminated string (strings end on the line they start)"
    if char.isprintable():
        return f"unexpected character {char!r}"
    return f"unexpected character U+{ord(char):04X}"


def _word_end(text: str, at: int) -> int:
    """Where a bad token starting at `at` ends: the next delimiter (a bad string: the
    end of its line)."""
    if text[at] == '"':
        end = text.find("\n", at)
        return len(text) if end < 0 else end
    end = at + 1
    n = len(text)
    while end < n and text[end] not in _DELIMITERS:
        end += 1
    return end


def _word_at(text: str, pos: int) -> str:
    start = pos
    while start > 0 and text[start - 1] not in _DELIMITERS:
        start -= 1
    return text[start : _word_end(text, pos)]
