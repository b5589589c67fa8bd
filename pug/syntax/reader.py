"""The reader: .pug text -> S-expression models with positions, plus comments.

The syntax is defined once, by ``grammars/pug.lark``. Its terminal regexes are
compiled into one scanner and, since the structure above the tokens is only nested
lists, a small stack machine builds them. This reads a 5,000-form file twenty times
faster than Lark's own LALR parser, which is kept as the reference
(`pug.syntax.lark_reader`); the test suite checks that both agree on generated text,
spans and comments included.

The reader recovers from syntax errors at top-level form boundaries: a form holding a
bad token or an unclosed list is dropped (and remembered, so later checks do not report
its name as undefined) and reading goes on, so `pug check` reports every error of a
file in one run. `read` keeps the simple contract: it raises the first error.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import lru_cache

from pug.errors import PugError, Span
from pug.resources import bundled
from pug.syntax import ast
from pug.syntax.sexpr import Atom, Comment, SExpr, SList

FORM_KEYWORDS = frozenset(ast.FORM_KEYWORDS)

_UNCLOSED = "unbalanced '(': this list is never closed"
_WS = " \t\f\r\n"  # the grammar's WS terminal (common.WS)
_DELIMITERS = set(_WS) | set('()";')

# grammar terminal -> atom kind
_KINDS = {
    "NUMBER": "number",
    "STRING": "string",
    "VARIABLE": "variable",
    "ATTRIBUTE": "attribute",
    "KEYWORD": "keyword",
    "SYMBOL": "symbol",
}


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


# ---------------------------------------------------------------- the grammar


def grammar_text() -> str:
    return bundled("grammars/pug.lark").read_text(encoding="utf-8")


_TERMINAL_LINE = re.compile(r"^([A-Z_][A-Z0-9_]*)(?:\.-?\d+)?[ \t]*:[ \t]*/(.*)/([imslux]*)[ \t]*$", re.MULTILINE)


def grammar_terminals(grammar: str) -> dict[str, str]:
    """The regex terminals of the grammar (``NAME: /regex/``), as Lark compiles them.
    Reading them directly skips building a Lark parser (a quarter of a second, most of
    it spent checking Lark's own meta-grammar); the test suite checks that the result
    equals what Lark itself makes of the grammar."""
    out = {}
    for name, body, flags in _TERMINAL_LINE.findall(grammar):
        body = body.replace("\\/", "/")
        out[name] = f"(?{flags}:{body})" if flags else body
    out["LPAR"], out["RPAR"] = r"\(", r"\)"  # the anonymous "(" and ")" of rule `list`
    return out


@lru_cache(maxsize=1)
def _scanner() -> re.Pattern:
    """One regex of the grammar's terminals, each a named group."""
    terminals = grammar_terminals(grammar_text())
    names = ["LPAR", "RPAR", "COMMENT", *_KINDS]
    missing = [n for n in names if n not in terminals]
    if missing:  # the grammar and this module must agree
        raise RuntimeError(f"grammar lacks terminals {missing}")
    return re.compile("|".join(f"(?P<{n}>{terminals[n]})" for n in names))


# ---------------------------------------------------------------- the fast reader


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
    """Parse text, recovering from syntax errors at top-level form boundaries.

    A list left open swallows the rest of the file; when that happens the text is read
    again taking a '(' at column 1 followed by a form keyword as the start of a new form
    (the form before it is the one never closed), so later forms are still checked."""
    result = _Reader(text, file, False).run()
    if any(e.message == _UNCLOSED for e in result.errors):
        result = _Reader(text, file, True).run()
    return result


class _Reader:
    def __init__(self, text: str, file: str, split_forms: bool) -> None:
        self.split_forms = split_forms
        self.text = text
        self.file = file
        self.errors: list[PugError] = []
        self.dropped: list[SList] = []

    def error(self, line: int, column: int, message: str) -> None:
        self.errors.append(PugError(Span(self.file, line, column), message, source=self.text))

    def run(self) -> ReadResult:
        file = self.file
        top: list[SExpr] = []
        comments: list[Comment] = []
        # open lists: (items of the enclosing list, line, column); `cur` collects the
        # innermost list's items; `broken` marks the current top-level form as dropped
        stack: list[tuple[list, int, int]] = []
        cur: list[SExpr] = top
        broken = False
        ws = _WS
        kinds = _KINDS
        finditer = _scanner().finditer
        split_forms = self.split_forms
        atom_, span_, slist_ = Atom, Span, SList  # locals: this loop runs once a token
        for lineno, text in enumerate(self.text.split("\n"), 1):
            pos = 0
            col1_open = False  # the last token was '(' at column 1 (a likely new form)
            for m in finditer(text):
                start, end = m.span()
                if start != pos and text[pos:start].strip(ws):
                    at = pos + len(text[pos:start]) - len(text[pos:start].lstrip(ws))
                    self.error(lineno, at + 1, bad_token_message(text, at))
                    if stack:
                        broken = True
                    pos = _word_end(text, at)
                    if pos > start:  # the rest of the bad word is not read as tokens
                        if pos >= len(text):
                            break
                        continue
                elif start < pos:  # inside a bad word
                    continue
                pos = end
                kind = m.lastgroup
                if kind == "LPAR":
                    stack.append((cur, lineno, start + 1))
                    cur = []
                    col1_open = start == 0
                    continue
                if kind == "RPAR":
                    col1_open = False
                    if not stack:
                        self.error(lineno, start + 1, "unbalanced ')': no '(' to close")
                        continue
                    outer, l0, c0 = stack.pop()
                    node = slist_(tuple(cur), span_(file, l0, c0, lineno, end + 1))
                    cur = outer
                    if stack:
                        cur.append(node)
                    elif broken:
                        self.dropped.append(node)
                        broken = False
                    else:
                        cur.append(node)
                    continue
                if kind == "COMMENT":
                    comments.append(Comment(lineno, start + 1, m.group().rstrip()))
                    continue
                word = m.group()
                if col1_open and split_forms and len(stack) > 1 and kind == "SYMBOL" and word in FORM_KEYWORDS:
                    # '(' at column 1 and a form keyword: the form before was never closed
                    _outer, l1, c1 = stack.pop()
                    if not broken:
                        self.error(stack[-1][1], stack[-1][2], _UNCLOSED)
                    self.dropped.append(_unwind(stack, cur=_outer, file=file))
                    stack = [(top, l1, c1)]
                    cur = []
                    broken = False
                col1_open = False
                cur.append(atom_(kinds[kind], word, span_(file, lineno, start + 1, lineno, end + 1)))
            else:
                if pos < len(text) and text[pos:].strip(ws):
                    at = pos + len(text[pos:]) - len(text[pos:].lstrip(ws))
                    self.error(lineno, at + 1, bad_token_message(text, at))
                    if stack:
                        broken = True
        if stack:
            if not broken:
                self.error(stack[-1][1], stack[-1][2], _UNCLOSED)
            self.dropped.append(_unwind(stack, cur=cur, file=file))
        self.errors.sort(key=lambda e: (e.span.line, e.span.column))
        return ReadResult(tuple(top), tuple(comments), self.errors, self.dropped)


def _unwind(stack: list[tuple[list, int, int]], cur: list, file: str) -> SList:
    """Close every open list (for a dropped form); returns the outermost, partly read."""
    items = cur
    node = None
    while stack:
        outer, l0, c0 = stack.pop()
        if node is not None:
            items.append(node)
        node = SList(tuple(items), Span(file, l0, c0))
        items = outer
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
