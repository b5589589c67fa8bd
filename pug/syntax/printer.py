"""The printer: AST -> canonical .pug text, and the formatter behind `pug fmt`.

Both go through one layout engine over S-expressions, so learned knowledge and a
formatted hand-written file look alike. Layout follows the paper's tables: the form
keyword and head on the first line, each ``:field`` on its own line indented two
spaces, a value kept on one line when it fits and otherwise broken with its items
aligned under the first. Comments found by the reader are re-attached to the item
they follow (same line) or precede (own line), and a list holding one is never
flattened, so formatting is idempotent.
"""

from __future__ import annotations

import bisect
import math

from pug.errors import Span
from pug.syntax import ast
from pug.syntax.forms import FORM_KEYWORDS, REPEAT, Field, form_of
from pug.syntax.sexpr import Atom, Comment, SExpr, SList

WIDTH = 88


# ---------------------------------------------------------------- AST -> S-expressions


def _sym(text: str) -> Atom:
    return Atom("symbol", text)


def _kw(text: str) -> Atom:
    return Atom("keyword", text)


def number_text(value: float | int) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"not a number: {value!r}")
    if isinstance(value, int):
        return str(value)
    if not math.isfinite(value):
        raise ValueError(f"cannot print non-finite number {value!r} as .pug")
    text = repr(float(value))
    return text


def string_text(value: str) -> str:
    """A string literal: backslash and quote escaped, newline and tab as \\n and \\t."""
    body = value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n").replace("\t", "\\t")
    return '"' + body + '"'


def _expr(e: ast.Expr | ast.Tuple) -> SExpr:
    match e:
        case ast.Num(value=v):
            return Atom("number", number_text(v))
        case ast.Var(name=n):
            return Atom("variable", "?" + n)
        case ast.Sym(name=n):
            return _sym(n)
        case ast.Str(value=v):
            return Atom("string", string_text(v))
        case ast.Call(op=op, args=args):
            return SList((_sym(op), *(_expr(a) for a in args)))
        case ast.Cond(clauses=clauses):
            return SList((_sym("cond"), *(SList((_expr(c.test), _expr(c.value))) for c in clauses)))
        case ast.Tuple(items=items):
            return SList(tuple(_expr(i) for i in items))
    raise TypeError(f"not an expression: {e!r}")


def _pattern(p: ast.Pattern) -> SList:
    items: list[SExpr] = [_sym(p.type)]
    for slot in p.slots:
        items += [Atom("attribute", "^" + slot.attr), _expr(slot.value)]
    return SList(tuple(items))


def _condition(c: ast.Condition) -> SList:
    if isinstance(c, ast.Not):
        return SList((_sym("not"), _pattern(c.pattern)))
    return _pattern(c)


def _head(h: ast.Head) -> SList:
    return SList((_sym(h.name), *(_expr(a) for a in h.args)))


def _binds(binds: tuple[ast.Bind, ...]) -> SList:
    return SList(tuple(SList((Atom("variable", "?" + b.var), _expr(b.expr))) for b in binds))


def _field(f: Field, value) -> SExpr:
    """One field's value as the table of forms says it is written."""
    match f.kind:
        case "patterns" | "actions" | "entities":
            return SList(tuple(_pattern(p) for p in value))
        case "conditions":
            return SList(tuple(_condition(c) for c in value))
        case "binds":
            return _binds(value)
        case "expr":
            return _expr(value)
        case "exprs":
            return SList(tuple(_expr(e) for e in value))
        case "target":
            return _condition(value)
        case "choice" | "world":
            return _sym(value)
        case "count":
            return Atom("number", str(value))
        case "fraction" | "number" | "positive":
            return Atom("number", number_text(value))
        case "repeats":
            reps = []
            for r in value:
                items: list[SExpr] = [_expr(r.count), _pattern(r.entity)]
                if r.draws:
                    items += [_kw(":draw"), _field(REPEAT.field(":draw"), r.draws)]
                reps.append(SList(tuple(items)))
            return SList(tuple(reps))
    raise AssertionError(f"field kind {f.kind!r} has no printer")


def to_sexpr(form: ast.Form) -> SList:
    """The S-expression a form prints as (fields left out when empty, unless the table
    of forms says they are always written)."""
    spec = form_of(form)
    if spec is None:
        raise TypeError(f"not a form: {form!r}")
    match form:
        case ast.Include(path=path):
            return SList((_sym("include"), _expr(ast.Str(path))))
        case ast.Function(name=name, params=params, body=body):
            return SList(
                (_sym("function"), _sym(name), SList(tuple(Atom("variable", "?" + p) for p in params)), _expr(body))
            )
        case ast.Control(entity=entity, attr=attr):
            head: list[SExpr] = [_sym(entity), Atom("attribute", "^" + attr)]
        case _ if spec.head == "pattern":
            head = [_pattern(form.head)]
        case _ if spec.head == "head":
            head = [_head(form.head)]
        case _:
            head = [_sym(form.name)]
    items: list[SExpr] = [_sym(spec.keyword), *head]
    for f in spec.fields:
        value = getattr(form, f.attr)
        if value is None or (value == () and not f.always):
            continue
        items += [_kw(f.keyword), _field(f, value)]
    return SList(tuple(items))


def print_form(form: ast.Form) -> str:
    """Canonical text of one form, with its provenance comment (if any) above it."""
    text = _Layout(()).top(to_sexpr(form))
    comment = getattr(form, "comment", None)
    if comment:
        text = "\n".join("; " + line if line else ";" for line in comment.splitlines()) + "\n" + text
    return text


def positioned(form: ast.Form, file: str) -> tuple[str, SList]:
    """`print_form`'s text and the form's S-expression with the spans reading that text
    as `file` would give, so a learned form gets real positions without a reparse."""
    layout = _Layout(())
    layout.spans = {}
    node = to_sexpr(form)
    out = _Out()
    layout._node(node, out, 0, top=True)
    text = out.finish()
    comment = getattr(form, "comment", None)
    offset = 0
    if comment:
        lines = comment.splitlines()
        offset = len(lines)
        text = "\n".join("; " + line if line else ";" for line in lines) + "\n" + text
    return text, _spanned(node, layout.spans, file, offset)


def _spanned(node: SExpr, spans: dict, file: str, offset: int) -> SExpr:
    line, col, end_line, end_col = spans[id(node)]
    span = Span(file, line + offset, col, end_line + offset, end_col)
    if isinstance(node, Atom):
        return Atom(node.kind, node.text, span)
    return SList(tuple(_spanned(i, spans, file, offset) for i in node.items), span)


def print_forms(forms) -> str:
    return "\n\n".join(print_form(f) for f in forms) + "\n"


def format_source(items: tuple[SExpr, ...], comments: tuple[Comment, ...]) -> str:
    """`pug fmt`: lay out already-read text canonically, keeping every comment."""
    return _Layout(comments).module(items)


# ---------------------------------------------------------------- layout engine


def _flat(node: SExpr) -> str:
    if isinstance(node, Atom):
        return node.text
    return "(" + " ".join(_flat(i) for i in node.items) + ")"


def _flat_form(node: SList) -> bool:
    """Short declarations stay on one line when they fit."""
    return isinstance(node.items[0], Atom) and node.items[0].text in ("include", "control")


def _start(node: SExpr) -> tuple[int, int]:
    return (node.span.line, node.span.column) if node.span else (0, 0)


def _end(node: SExpr) -> tuple[int, int]:
    return (node.span.end_line, node.span.end_column) if node.span else (0, 0)


class _Out:
    """Lines being written; trailing comments wait for the end of their line."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.cur = ""
        self.pending: list[str] = []
        self.last_commented = False  # the last line ended in a comment

    @property
    def col(self) -> int:
        return len(self.cur)

    def write(self, text: str) -> None:
        self.cur += text

    def trailing(self, comment: str) -> None:
        self.pending.append(comment)

    def newline(self, indent: int) -> None:
        """End the line. The first trailing comment waiting ends it; any more go on
        lines of their own (two comments on one line would read back as one)."""
        line = self.cur.rstrip()
        extra: list[str] = []
        self.last_commented = bool(self.pending)
        if self.pending:
            line += "  " + self.pending[0]
            extra = self.pending[1:]
            self.pending = []
        self.lines.append(line)
        self.lines.extend(" " * indent + c for c in extra)
        self.cur = " " * indent

    def finish(self) -> str:
        if self.cur.strip() or self.pending:
            self.newline(0)
        return "\n".join(self.lines)


class _Layout:
    def __init__(self, comments: tuple[Comment, ...]) -> None:
        self.comments = sorted(comments, key=lambda c: (c.line, c.column))
        self.keys = [(c.line, c.column) for c in self.comments]
        self._block_cache: dict[int, bool] = {}
        # id(node) -> (line, column, end line, end column) as written, when asked (positioned)
        self.spans: dict[int, tuple[int, int, int, int]] | None = None

    # comments strictly inside the span of `node`
    def _inside(self, node: SExpr) -> list[Comment]:
        if node.span is None or not self.comments:
            return []
        lo = bisect.bisect_right(self.keys, _start(node))
        hi = bisect.bisect_left(self.keys, _end(node))
        return self.comments[lo:hi]

    def _own(self, node: SList) -> list[tuple[int, bool, Comment]]:
        """Comments in `node` but in none of its children: (child index, trailing?, comment)."""
        out = []
        for c in self._inside(node):
            pos = (c.line, c.column)
            index = 0
            inside_child = False
            for i, child in enumerate(node.items):
                if child.span is None:
                    continue
                if _start(child) <= pos < _end(child):
                    inside_child = True
                    break
                if _end(child) <= pos:
                    index = i + 1
            if inside_child:
                continue
            trailing = (
                index > 0 and node.items[index - 1].span is not None and node.items[index - 1].span.end_line == c.line
            )
            out.append((index, trailing, c))
        return out

    def _fits(self, node: SExpr, col: int) -> bool:
        """Whether `node` can be written on one line from column `col`: short enough,
        and holding no comment that must stay inside it."""
        return col + len(_flat(node)) <= WIDTH and not self._blocking(node)

    def _blocking(self, node: SExpr) -> bool:
        """Whether a comment inside `node` forces it onto several lines. A comment after
        a list's last item, on that item's line, does not: written flat, the list ends
        the line and the comment follows it (where a second run finds it too)."""
        if not isinstance(node, SList) or not self._inside(node):
            return False
        key = id(node)
        if key not in self._block_cache:
            last = len(node.items)
            self._block_cache[key] = any(not (i == last and t) for i, t, _c in self._own(node)) or any(
                self._blocking(child) for child in node.items
            )
        return self._block_cache[key]

    def module(self, items: tuple[SExpr, ...]) -> str:
        """A whole file: forms and the comments between them. Forms are separated by a
        blank line, except one-line forms (e.g. control declarations) that were on
        adjacent lines; other blank lines are kept as one."""
        starts = [_start(i) for i in items]  # items are in source order
        ends = [_end(i) for i in items]

        def between_forms(pos: tuple[int, int]) -> bool:
            k = bisect.bisect_left(starts, pos) - 1  # the last form starting before pos
            return k < 0 or not pos < ends[k]

        entries = [(start, 0, item) for start, item in zip(starts, items, strict=True)]
        entries += [((c.line, c.column), 1, c) for c in self.comments if between_forms((c.line, c.column))]
        entries.sort(key=lambda t: (t[0], t[1]))
        lines: list[str] = []
        prev_end_line: int | None = None
        prev_one_line = False  # the previous entry was a form printed on one line
        prev_form = False
        prev_commented = False  # the last line written ends in a comment
        for pos, is_comment, obj in entries:
            line = pos[0]
            if is_comment and prev_end_line == line and lines:
                if prev_commented:  # the form's last line has a comment already
                    lines.append(obj.text)
                else:
                    lines[-1] += "  " + obj.text  # trailing comment of a top-level form
                    prev_commented = True
                continue
            if is_comment:
                if prev_end_line is not None and line - prev_end_line > 1:
                    lines.append("")
                lines.append(obj.text)
                prev_end_line, prev_form, prev_one_line, prev_commented = line, False, False, True
                continue
            out = _Out()
            self._node(obj, out, 0, top=True)
            text = out.finish().split("\n")
            if prev_end_line is not None:
                gap = line - prev_end_line > 1
                together = prev_form and prev_one_line and len(text) == 1
                if gap or (prev_form and not together):
                    lines.append("")
            lines.extend(text)
            prev_end_line = obj.span.end_line if obj.span else line
            prev_form, prev_one_line, prev_commented = True, len(text) == 1, out.last_commented
        result = "\n".join(lines).rstrip("\n")
        return result + "\n" if result else ""

    def top(self, node: SList) -> str:
        out = _Out()
        self._node(node, out, 0, top=True)
        return out.finish()

    def _node(self, node: SExpr, out: _Out, indent: int, top: bool = False) -> None:
        spans = self.spans
        if spans is None:
            self._lay(node, out, indent, top)
            return
        line, col = len(out.lines) + 1, out.col + 1
        self._lay(node, out, indent, top)
        if isinstance(node, SList) and (not node.items or id(node.items[0]) not in spans):
            self._place_flat(node, line, col)  # written flat: its items were not visited
        spans[id(node)] = (line, col, len(out.lines) + 1, out.col + 1)

    def _place_flat(self, node: SExpr, line: int, col: int) -> int:
        """Record the positions of a node written as `_flat(node)` from `col`; returns
        the column after it."""
        if isinstance(node, Atom):
            end = col + len(node.text)
        else:
            end = col + 1  # "("
            for k, item in enumerate(node.items):
                end = self._place_flat(item, line, end + (1 if k else 0))
            end += 1  # ")"
        self.spans[id(node)] = (line, col, line, end)
        return end

    def _lay(self, node: SExpr, out: _Out, indent: int, top: bool) -> None:
        if isinstance(node, Atom):
            out.write(node.text)
            return
        fits = self._fits(node, out.col)
        items = node.items
        is_form = top and items and isinstance(items[0], Atom) and items[0].text in FORM_KEYWORDS
        if fits and (not top or _flat_form(node) or not (is_form and self._has_fields(node))):
            out.write(_flat(node))
            for c in self._inside(node):  # comments after the last item: end of the line
                out.trailing(c.text)
            return
        own = self._own(node)
        if is_form and self._has_fields(node):
            self._form(node, own, out)
            return
        self._broken(node, own, out)

    @staticmethod
    def _has_fields(node: SList) -> bool:
        return any(isinstance(i, Atom) and i.kind == "keyword" for i in node.items) or (
            isinstance(node.items[0], Atom) and node.items[0].text == "function"
        )

    def _sep(self, own, index: int, out: _Out, indent: int, same_line: bool) -> None:
        """Separate item `index` from the one before: a space, or a line break (forced
        when a comment sits between them, or one waits for the end of the line).
        Trailing comments end the previous line."""
        trailing = [c for i, t, c in own if i == index and t]
        leading = [c for i, t, c in own if i == index and not t]
        for c in trailing:
            out.trailing(c.text)
        if same_line and not out.pending and not leading:
            if out.cur and not out.cur.endswith(("(", " ")):
                out.write(" ")
            return
        if out.cur.strip() or out.pending:
            out.newline(indent)
        for c in leading:
            out.write(c.text)
            out.newline(indent)

    def _close(self, own, node: SList, out: _Out, indent: int) -> None:
        """The closing paren; comments after the last item end the line after it."""
        leading = [c for i, t, c in own if i == len(node.items) and not t]
        if leading:  # the comments go on their own lines, trailing ones before them
            self._sep(own, len(node.items), out, indent, False)
        out.write(")")
        if not leading:
            for i, t, c in own:
                if i == len(node.items) and t:
                    out.trailing(c.text)

    def _form(self, node: SList, own, out: _Out) -> None:
        """``(keyword head`` then one ``:field value`` a line, or a function's body."""
        items = node.items
        out.write("(")
        self._sep(own, 0, out, 1, True)
        self._node(items[0], out, 1)
        # the head (and, for functions, the parameter list) stay on the first line
        first_line_items = 3 if items[0].text in ("function", "control") else 2
        for j in range(1, min(first_line_items, len(items))):
            self._sep(own, j, out, 2, True)
            self._node(items[j], out, out.col)
        i = first_line_items
        while i < len(items):
            self._sep(own, i, out, 2, False)
            key = items[i]
            if isinstance(key, Atom) and key.kind == "keyword" and i + 1 < len(items):
                self._node(key, out, 2)
                indent = out.col + 1
                self._sep(own, i + 1, out, indent, True)
                self._node(items[i + 1], out, out.col)
                i += 2
            else:
                self._node(key, out, 2)
                i += 1
        self._close(own, node, out, 2)

    def _broken(self, node: SList, own, out: _Out) -> None:
        items = node.items
        out.write("(")
        base = out.col
        if not items:
            self._close(own, node, out, base)
            return
        head = items[0]
        self._sep(own, 0, out, base, True)
        self._node(head, out, base)
        rest = list(range(1, len(items)))
        if isinstance(head, Atom) and head.kind == "symbol" and rest:
            pattern = any(isinstance(items[k], Atom) and items[k].kind == "attribute" for k in rest)
            align = out.col + 1
            k = rest[0]
            first = True
            while k < len(items):
                self._sep(own, k, out, align, first)
                first = False
                self._node(items[k], out, align)
                if pattern and isinstance(items[k], Atom) and items[k].kind == "attribute" and k + 1 < len(items):
                    self._sep(own, k + 1, out, out.col + 1, True)
                    self._node(items[k + 1], out, out.col)
                    k += 2
                else:
                    k += 1
            self._close(own, node, out, align)
            return
        for k in rest:
            self._sep(own, k, out, base, False)
            self._node(items[k], out, base)
        self._close(own, node, out, base)
