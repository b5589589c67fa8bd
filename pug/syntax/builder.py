"""The builder: S-expression models -> AST forms, collecting every structural error.

Each top-level form is ``(keyword head :field value ...)``; the table of forms
(pug/syntax/forms.py) says what its head is, which fields it takes and requires, and how
each field's value is read. Errors do not stop the build: the offending form is
skipped and the rest still checked, so `pug check` reports all of them in one run.
"""

from __future__ import annotations

import re

from pug.errors import PugError, Span, did_you_mean
from pug.syntax import ast
from pug.syntax.forms import FORM_KEYWORDS, FORMS, REPEAT, Field, Form
from pug.syntax.sexpr import Atom, SExpr, SList

# form keyword -> (allowed fields, required fields), from the one table of forms
FIELDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    f.keyword: (f.allowed, f.required) for f in (*FORMS.values(), REPEAT)
}


class Builder:
    def __init__(self, file: str, source: str | None = None) -> None:
        self.file = file
        self.source = source
        self.errors: list[PugError] = []
        # (kind, name) of forms dropped because of an error, so that the checker does not
        # also report their names as undefined where they are used
        self.broken: set[tuple[str, str]] = set()

    # ------------------------------------------------------------ helpers
    def fail(self, node: SExpr | Span | None, message: str) -> None:
        span = node if isinstance(node, Span) or node is None else node.span
        self.errors.append(PugError(span, message, source=self.source))

    def module(self, items: tuple[SExpr, ...]) -> ast.Module:
        forms = []
        for item in items:
            form = self.form(item)
            if form is not None:
                forms.append(form)
        return ast.Module(self.file, tuple(forms))

    # ------------------------------------------------------------ top level
    def form(self, node: SExpr) -> ast.Form | None:
        if not isinstance(node, SList) or not node.items:
            self.fail(node, "expected a top-level form such as (concept ...) or (skill ...)")
            return None
        key = node.items[0]
        if not (isinstance(key, Atom) and key.kind == "symbol" and key.text in FORM_KEYWORDS):
            text = key.text if isinstance(key, Atom) else "(...)"
            self.fail(
                key,
                f"unknown form '{text}'{did_you_mean(text, FORM_KEYWORDS)}; expected one of {', '.join(FORM_KEYWORDS)}",
            )
            return None
        count = len(self.errors)
        spec = FORMS[key.text]
        builder = getattr(self, "form_" + key.text, None)
        built = builder(node) if builder is not None else self.generic(node, spec)
        if len(self.errors) == count:
            return built
        name = form_name(node)
        if name is not None:
            self.broken.add(name)
        return None

    def generic(self, node: SList, spec: Form) -> ast.Form | None:
        """A form with a head of the table's kind followed by its fields."""
        values: dict[str, object] = {}
        if spec.head == "name":
            if len(node.items) < 2 or not _is(node.items[1], "symbol"):
                self.fail(node, f"{spec.keyword} needs a name: {spec.example}")
                return None
            values["name"] = node.items[1].text
        else:
            head = None
            if len(node.items) > 1:
                head = self.pattern(node.items[1], "match") if spec.head == "pattern" else self.head(node.items[1])
            if head is None:
                if len(node.items) <= 1:
                    self.fail(node, f"{spec.keyword} needs a head such as {spec.example}")
                return None
            values["head"] = head
        fields = self.fields(node, spec, 2)
        if fields is None:
            return None
        for f in spec.fields:
            if f.keyword in fields:
                raw = fields[f.keyword]
                if f.nonempty and isinstance(raw, SList) and not raw.items:
                    self.fail(raw, f"{spec.keyword} {f.keyword} is empty: it needs at least {f.nonempty}")
                values[f.attr] = self.field_value(f, raw, spec.keyword)
                if f.kind == "world" and "world_span" in spec.node.__dataclass_fields__:
                    values["world_span"] = fields[f.keyword].span
        if spec.keyword == "concept" and ":elements" not in fields and ":conditions" not in fields:
            self.fail(node.items[0], "concept needs :elements or :conditions to match against")
        return spec.node(**{k: v for k, v in values.items() if v is not None}, span=node.span)

    def field_value(self, f: Field, raw: SExpr, kind: str) -> object:
        """One field's value, read as the table of forms says (None after an error)."""
        match f.kind:
            case "patterns":
                return self.patterns(raw, "match")
            case "actions":
                return self.patterns(raw, "expr")
            case "entities":
                entities = self.patterns(raw, "match")
                for entity in entities:
                    for slot in entity.slots:
                        if not _constant(slot.value):
                            self.fail(
                                slot.span,
                                f"entity attribute ^{slot.attr} must be a constant: a number, a symbol, "
                                "a string or a tuple of them",
                            )
                return entities
            case "conditions":
                return self.conditions(raw)
            case "binds":
                return self.binds(raw)
            case "expr":
                return self.expr(raw)
            case "exprs":
                if not isinstance(raw, SList):
                    self.fail(raw, "expected a list of tests, e.g. ((< ?x 9.5))")
                    return ()
                return tuple(e for e in (self.expr(i) for i in raw.items) if e is not None)
            case "target":
                return self.target(raw)
            case "choice":
                wanted = " or ".join(f.choices)
                if not _is(raw, "symbol"):
                    self.fail(raw, f"{kind} {f.keyword} must be {wanted}")
                elif raw.text not in f.choices:
                    self.fail(
                        raw, f"{kind} {f.keyword} must be {wanted}, not '{raw.text}'{did_you_mean(raw.text, f.choices)}"
                    )
                else:
                    return raw.text
                return None
            case "world":
                if _is(raw, "symbol"):
                    return raw.text
                self.fail(raw, f"{kind} :world must be a name such as rover2d or process")
                return None
            case "count":
                n = self.number(raw)
                if n is None:
                    return None
                if int(n) != n or n < 1:
                    self.fail(raw, f"{f.keyword} must be a positive integer")
                return int(n)
            case "fraction":
                x = self.number(raw)
                if x is not None and not 0.0 < x <= 1.0:
                    self.fail(raw, f"{f.keyword} must lie in (0, 1]")
                return None if x is None else float(x)
            case "number":
                x = self.number(raw)
                return None if x is None else float(x)
            case "positive":
                x = self.number(raw)
                if x is not None and x <= 0:
                    self.fail(raw, f"a {kind}'s {f.keyword} must be positive")
                return None if x is None else float(x)
            case "repeats":
                if not isinstance(raw, SList):
                    self.fail(raw, "expected a list of repeats, e.g. ((?n (object ^id B ...) :draw (...)))")
                    return ()
                return tuple(r for r in (self.repeat(i) for i in raw.items) if r is not None)
        raise AssertionError(f"field kind {f.kind!r} has no reader")

    def fields(self, node: SList, spec: Form, start: int) -> dict[str, SExpr] | None:
        """Read ``:field value`` pairs from node.items[start:]."""
        kind = spec.keyword
        allowed, required = spec.allowed, spec.required
        found: dict[str, SExpr] = {}
        items = node.items
        i = start
        while i < len(items):
            key = items[i]
            if not (isinstance(key, Atom) and key.kind == "keyword"):
                self.fail(key, f"expected a field keyword such as {allowed[0]} in this {kind}")
                return None
            if key.text not in allowed:
                self.fail(key, f"unknown field '{key.text}' in {kind}{did_you_mean(key.text, allowed)}")
            elif key.text in found:
                self.fail(key, f"field '{key.text}' given twice")
            if i + 1 >= len(items):
                self.fail(key, f"field '{key.text}' has no value")
                return None
            found[key.text] = items[i + 1]
            i += 2
        for name in required:
            if name not in found:
                self.fail(node.items[0], f"{kind} is missing its required field '{name}'")
        return found

    def form_include(self, node: SList) -> ast.Include | None:
        if len(node.items) != 2 or not (isinstance(node.items[1], Atom) and node.items[1].kind == "string"):
            self.fail(node, 'include takes one file name in quotes: (include "rover.pug")')
            return None
        return ast.Include(_string_value(node.items[1]), node.span)

    def form_function(self, node: SList) -> ast.Function | None:
        if len(node.items) != 4:
            self.fail(node, "function takes a name, a parameter list and a body: (function f (?x) body)")
            return None
        name, params, body = node.items[1:]
        if not (isinstance(name, Atom) and name.kind == "symbol"):
            self.fail(name, "function name must be a symbol")
            return None
        if not isinstance(params, SList) or any(
            not (isinstance(p, Atom) and p.kind == "variable") for p in params.items
        ):
            self.fail(params, "function parameters must be a list of ?variables")
            return None
        names = tuple(p.text[1:] for p in params.items)
        if len(set(names)) != len(names):
            self.fail(params, "function parameters must be distinct")
        expr = self.expr(body)
        return ast.Function(name.text, names, expr, node.span) if expr is not None else None

    def form_control(self, node: SList) -> ast.Control | None:
        items = node.items
        if len(items) < 3 or not _is(items[1], "symbol") or not _is(items[2], "attribute"):
            self.fail(node, "control takes an entity type and an attribute: (control robot ^move-rate :max 0.1)")
            return None
        spec = FORMS["control"]
        fields = self.fields(node, spec, 3)
        if fields is None or ":max" not in fields:
            return None
        bound = self.field_value(spec.field(":max"), fields[":max"], "control")
        if bound is None:
            return None
        return ast.Control(items[1].text, items[2].text[1:], bound, node.span)

    def repeat(self, node: SExpr) -> ast.Repeat | None:
        if not isinstance(node, SList) or len(node.items) < 2:
            self.fail(node, "a repeat is (COUNT (type ^attr value ...) :draw (...))")
            return None
        count = self.expr(node.items[0])
        entity = self.pattern(node.items[1], "expr")
        fields = self.fields(node, REPEAT, 2)
        if count is None or entity is None or fields is None:
            return None
        return ast.Repeat(count, entity, self.binds(fields.get(":draw")), node.span)

    # ------------------------------------------------------------ sub-forms
    def head(self, node: SExpr) -> ast.Head | None:
        if not isinstance(node, SList) or not node.items or not _is(node.items[0], "symbol"):
            self.fail(node, "expected a head such as (move-to ?r ?o)")
            return None
        args = []
        for arg in node.items[1:]:
            if not (isinstance(arg, Atom) and arg.kind in ("variable", "symbol")):
                self.fail(arg, "head arguments must be ?variables or symbols")
                return None
            args.append(self.expr(arg))
        return ast.Head(node.items[0].text, tuple(args), node.span)

    def pattern(self, node: SExpr, context: str) -> ast.Pattern | None:
        """``(type ^attr value ...)``; lists as values are tuples ("match") or expressions ("expr")."""
        if not isinstance(node, SList) or not node.items or not _is(node.items[0], "symbol"):
            self.fail(node, "expected a pattern such as (robot ^id ?r ^radius ?rr)")
            return None
        slots = []
        items = node.items
        i = 1
        seen: set[str] = set()
        while i < len(items):
            attr = items[i]
            if not _is(attr, "attribute"):
                self.fail(attr, "expected an ^attribute in this pattern")
                return None
            if i + 1 >= len(items):
                self.fail(attr, f"attribute '{attr.text}' has no value")
                return None
            if attr.text in seen:
                self.fail(attr, f"attribute '{attr.text}' given twice in one pattern")
            seen.add(attr.text)
            raw = items[i + 1]
            if isinstance(raw, SList) and context == "match":
                terms = [self.term(t) for t in raw.items]
                if any(t is None for t in terms):
                    return None
                value: ast.Value | None = ast.Tuple(tuple(terms), raw.span)
            else:
                value = self.expr(raw)
            if value is None:
                return None
            slots.append(ast.Slot(attr.text[1:], value, attr.span))
            i += 2
        return ast.Pattern(items[0].text, tuple(slots), node.span)

    def term(self, node: SExpr) -> ast.Expr | None:
        if isinstance(node, Atom) and node.kind in ("variable", "symbol", "number", "string"):
            return self.expr(node)
        self.fail(node, "a tuple such as (?r ?o) may hold only variables and constants")
        return None

    def patterns(self, node: SExpr | None, context: str) -> tuple[ast.Pattern, ...]:
        if node is None:
            return ()
        if not isinstance(node, SList):
            self.fail(node, "expected a list of patterns, e.g. ((robot ^id ?r))")
            return ()
        out = [self.pattern(item, context) for item in node.items]
        return tuple(p for p in out if p is not None)

    def condition(self, node: SExpr) -> ast.Condition | None:
        if isinstance(node, SList) and node.items and _is(node.items[0], "symbol") and node.items[0].text == "not":
            if len(node.items) != 2:
                self.fail(node, "(not ...) takes exactly one pattern")
                return None
            inner = self.pattern(node.items[1], "match")
            return ast.Not(inner, node.span) if inner is not None else None
        return self.pattern(node, "match")

    def conditions(self, node: SExpr | None) -> tuple[ast.Condition, ...]:
        if node is None:
            return ()
        if not isinstance(node, SList):
            self.fail(node, "expected a list of conditions, e.g. ((robot-at ^id (?r ?o)))")
            return ()
        out = [self.condition(item) for item in node.items]
        return tuple(c for c in out if c is not None)

    def target(self, node: SExpr) -> ast.Condition | None:
        # Table 1 (b) writes the target inside an extra list; accept and normalise it.
        if isinstance(node, SList) and len(node.items) == 1 and isinstance(node.items[0], SList):
            node = node.items[0]
        return self.condition(node)

    def binds(self, node: SExpr | None) -> tuple[ast.Bind, ...]:
        if node is None:
            return ()
        if not isinstance(node, SList):
            self.fail(node, "expected a list of bindings, e.g. ((?b (- ?d ?r)))")
            return ()
        out = []
        for item in node.items:
            if not (isinstance(item, SList) and len(item.items) == 2 and _is(item.items[0], "variable")):
                self.fail(item, "a binding is (?variable expression)")
                continue
            expr = self.expr(item.items[1])
            if expr is not None:
                out.append(ast.Bind(item.items[0].text[1:], expr, item.span))
        return tuple(out)

    def number(self, node: SExpr) -> float | int | None:
        if _is(node, "number"):
            return _number_value(node.text)
        self.fail(node, "expected a number")
        return None

    # ------------------------------------------------------------ expressions
    def expr(self, node: SExpr) -> ast.Expr | None:
        if isinstance(node, Atom):
            if node.kind == "number":
                return ast.Num(_number_value(node.text), node.span)
            if node.kind == "variable":
                return ast.Var(node.text[1:], node.span)
            if node.kind == "symbol":
                return ast.Sym(node.text, node.span)
            if node.kind == "string":
                return ast.Str(_string_value(node), node.span)
            self.fail(node, f"'{node.text}' cannot stand in an expression")
            return None
        if not node.items:
            self.fail(node, "empty expression ()")
            return None
        op = node.items[0]
        if not _is(op, "symbol"):
            self.fail(op, "expected an operator name at the start of this expression")
            return None
        if op.text == "cond":
            return self.cond(node)
        args = [self.expr(a) for a in node.items[1:]]
        if any(a is None for a in args):
            return None
        return ast.Call(op.text, tuple(args), node.span, op.span)

    def cond(self, node: SList) -> ast.Cond | None:
        clauses = []
        for clause in node.items[1:]:
            if not (isinstance(clause, SList) and len(clause.items) == 2):
                self.fail(clause, "a cond clause is (test value)")
                return None
            test, value = self.expr(clause.items[0]), self.expr(clause.items[1])
            if test is None or value is None:
                return None
            clauses.append(ast.CondClause(test, value, clause.span))
        if not clauses:
            self.fail(node, "cond needs at least one clause")
            return None
        return ast.Cond(tuple(clauses), node.span)


def _is(node: SExpr, kind: str) -> bool:
    return isinstance(node, Atom) and node.kind == kind


def _constant(value: ast.Value) -> bool:
    if isinstance(value, ast.Tuple):
        return all(_constant(v) for v in value.items)
    return isinstance(value, (ast.Num, ast.Sym, ast.Str))


def _number_value(text: str) -> float | int:
    if any(c in text for c in ".eE"):
        return float(text)
    return int(text)


_ESCAPES = {"n": "\n", "t": "\t"}


def _string_value(atom: Atom) -> str:
    """The text of a string literal: backslash escapes the next character (\\n and \\t
    are a newline and a tab)."""
    body = atom.text[1:-1]
    if "\\" not in body:
        return body
    return re.sub(r"\\(.)", lambda m: _ESCAPES.get(m.group(1), m.group(1)), body)


def form_name(node: SExpr) -> tuple[str, str] | None:
    """(kind, name) of a top-level form, as far as it can be read: what the form would
    define. Controls are named "TYPE ^attr"."""
    if not isinstance(node, SList) or len(node.items) < 2 or not _is(node.items[0], "symbol"):
        return None
    kind, second = node.items[0].text, node.items[1]
    spec = FORMS.get(kind)
    if spec is None:
        return None
    if spec.head in ("pattern", "head"):
        if isinstance(second, SList) and second.items and _is(second.items[0], "symbol"):
            return kind, second.items[0].text
        return None
    if kind == "control":
        if _is(second, "symbol") and len(node.items) > 2 and _is(node.items[2], "attribute"):
            return kind, f"{second.text} {node.items[2].text}"
        return None
    if (spec.head == "name" or kind == "function") and _is(second, "symbol"):
        return kind, second.text
    return None


def build(items: tuple[SExpr, ...], file: str, source: str | None = None) -> tuple[ast.Module, list[PugError]]:
    builder = Builder(file, source)
    module = builder.module(items)
    return module, builder.errors
