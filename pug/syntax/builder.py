"""The builder: S-expression models -> AST forms, collecting every structural error.

Each top-level form is ``(keyword head :field value ...)``; FIELDS says which fields a
form takes and which it requires. Errors do not stop the build: the offending form is
skipped and the rest still checked, so `pug check` reports all of them in one run.
"""

from __future__ import annotations

import re

from pug.errors import PugError, Span, did_you_mean
from pug.syntax import ast
from pug.syntax.sexpr import Atom, SExpr, SList

# form keyword -> (allowed fields, required fields)
FIELDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "concept": ((":elements", ":conditions", ":binds", ":veracity"), ()),
    "skill": ((":elements", ":conditions", ":binds", ":control", ":target"), (":control", ":target")),
    "process": ((":elements", ":conditions", ":binds", ":changes"), (":changes",)),
    "motive": ((":elements", ":conditions", ":binds", ":function", ":type"), (":function",)),
    "scenario": ((":world", ":entities", ":goals", ":max-cycles", ":threshold"), (":entities", ":goals")),
    "family": (
        (":world", ":draw", ":entities", ":repeat", ":require", ":clearance", ":goals", ":max-cycles", ":threshold"),
        (":entities", ":goals"),
    ),
    "repeat": ((":draw",), ()),
    "control": ((":max",), (":max",)),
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
        if not (isinstance(key, Atom) and key.kind == "symbol" and key.text in ast.FORM_KEYWORDS):
            text = key.text if isinstance(key, Atom) else "(...)"
            self.fail(
                key,
                f"unknown form '{text}'{did_you_mean(text, ast.FORM_KEYWORDS)}; "
                f"expected one of {', '.join(ast.FORM_KEYWORDS)}",
            )
            return None
        count = len(self.errors)
        built = getattr(self, "form_" + key.text)(node)
        if len(self.errors) == count:
            return built
        name = form_name(node)
        if name is not None:
            self.broken.add(name)
        return None

    def fields(self, node: SList, kind: str, start: int) -> dict[str, SExpr] | None:
        """Read ``:field value`` pairs from node.items[start:]."""
        allowed, required = FIELDS[kind]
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
        fields = self.fields(node, "control", 3)
        if fields is None or ":max" not in fields:
            return None
        bound = self.number(fields[":max"])
        if bound is None:
            return None
        if bound <= 0:
            self.fail(fields[":max"], "a control's :max must be positive")
        return ast.Control(items[1].text, items[2].text[1:], float(bound), node.span)

    def form_concept(self, node: SList) -> ast.Concept | None:
        head = self.pattern(node.items[1], "match") if len(node.items) > 1 else None
        if head is None:
            if len(node.items) <= 1:
                self.fail(node, "concept needs a head such as (robot-at ^id (?r ?o))")
            return None
        fields = self.fields(node, "concept", 2)
        if fields is None:
            return None
        if ":elements" not in fields and ":conditions" not in fields:
            self.fail(node.items[0], "concept needs :elements or :conditions to match against")
        return ast.Concept(
            head=head,
            elements=self.patterns(fields.get(":elements"), "match"),
            conditions=self.conditions(fields.get(":conditions")),
            binds=self.binds(fields.get(":binds")),
            veracity=self.expr(fields[":veracity"]) if ":veracity" in fields else None,
            span=node.span,
        )

    def form_skill(self, node: SList) -> ast.Skill | None:
        head = self.head(node.items[1]) if len(node.items) > 1 else None
        if head is None:
            if len(node.items) <= 1:
                self.fail(node, "skill needs a head such as (move-to ?r ?o)")
            return None
        fields = self.fields(node, "skill", 2)
        if fields is None:
            return None
        return ast.Skill(
            head=head,
            elements=self.patterns(fields.get(":elements"), "match"),
            conditions=self.conditions(fields.get(":conditions")),
            binds=self.binds(fields.get(":binds")),
            control=self.patterns(fields.get(":control"), "expr"),
            target=self.target(fields[":target"]) if ":target" in fields else None,
            span=node.span,
        )

    def form_process(self, node: SList) -> ast.Process | None:
        head = self.head(node.items[1]) if len(node.items) > 1 else None
        if head is None:
            if len(node.items) <= 1:
                self.fail(node, "process needs a head such as (move-wrt-object ?r ?o)")
            return None
        fields = self.fields(node, "process", 2)
        if fields is None:
            return None
        return ast.Process(
            head=head,
            elements=self.patterns(fields.get(":elements"), "match"),
            conditions=self.conditions(fields.get(":conditions")),
            binds=self.binds(fields.get(":binds")),
            changes=self.patterns(fields.get(":changes"), "expr"),
            span=node.span,
        )

    def form_motive(self, node: SList) -> ast.Motive | None:
        head = self.pattern(node.items[1], "match") if len(node.items) > 1 else None
        if head is None:
            if len(node.items) <= 1:
                self.fail(node, "motive needs a head such as (robot-at ^id (?r ?o))")
            return None
        fields = self.fields(node, "motive", 2)
        if fields is None:
            return None
        kind = "achievement"
        if ":type" in fields:
            t = fields[":type"]
            if not _is(t, "symbol"):
                self.fail(t, "motive :type must be achievement or maintenance")
            elif t.text not in ("achievement", "maintenance"):
                self.fail(
                    t,
                    f"motive :type must be achievement or maintenance, not '{t.text}'"
                    f"{did_you_mean(t.text, ('achievement', 'maintenance'))}",
                )
            else:
                kind = t.text
        return ast.Motive(
            head=head,
            elements=self.patterns(fields.get(":elements"), "match"),
            conditions=self.conditions(fields.get(":conditions")),
            binds=self.binds(fields.get(":binds")),
            function=self.expr(fields[":function"]) if ":function" in fields else None,
            type=kind,
            span=node.span,
        )

    def form_scenario(self, node: SList) -> ast.Scenario | None:
        if len(node.items) < 2 or not _is(node.items[1], "symbol"):
            self.fail(node, "scenario needs a name: (scenario approach :world rover2d ...)")
            return None
        fields = self.fields(node, "scenario", 2)
        if fields is None:
            return None
        world = self.world(fields, "scenario")
        entities = self.patterns(fields.get(":entities"), "match")
        for entity in entities:
            for slot in entity.slots:
                if not _constant(slot.value):
                    self.fail(
                        slot.span,
                        f"entity attribute ^{slot.attr} must be a constant: a number, a symbol, a string or a tuple of them",
                    )
        max_cycles, threshold = self.limits(fields)
        return ast.Scenario(
            name=node.items[1].text,
            world=world,
            world_span=fields[":world"].span if ":world" in fields else None,
            entities=entities,
            goals=self.conditions(fields.get(":goals")),
            max_cycles=max_cycles,
            threshold=threshold,
            span=node.span,
        )

    def world(self, fields: dict[str, SExpr], kind: str) -> str:
        """A scenario's or family's :world (default rover2d)."""
        if ":world" not in fields:
            return "rover2d"
        if _is(fields[":world"], "symbol"):
            return fields[":world"].text
        self.fail(fields[":world"], f"{kind} :world must be a name such as rover2d or process")
        return "rover2d"

    def limits(self, fields: dict[str, SExpr]) -> tuple[int | None, float | None]:
        """:max-cycles and :threshold of a scenario or family."""
        max_cycles = None
        if ":max-cycles" in fields:
            n = self.number(fields[":max-cycles"])
            if n is not None:
                if int(n) != n or n < 1:
                    self.fail(fields[":max-cycles"], ":max-cycles must be a positive integer")
                max_cycles = int(n)
        threshold = None
        if ":threshold" in fields:
            threshold = self.number(fields[":threshold"])
            if threshold is not None and not 0.0 < threshold <= 1.0:
                self.fail(fields[":threshold"], ":threshold must lie in (0, 1]")
        return max_cycles, None if threshold is None else float(threshold)

    def form_family(self, node: SList) -> ast.Family | None:
        if len(node.items) < 2 or not _is(node.items[1], "symbol"):
            self.fail(node, "family needs a name: (family approach :draw (...) :entities (...) ...)")
            return None
        fields = self.fields(node, "family", 2)
        if fields is None:
            return None
        world = self.world(fields, "family")
        repeats = []
        raw = fields.get(":repeat")
        if raw is not None:
            if not isinstance(raw, SList):
                self.fail(raw, "expected a list of repeats, e.g. ((?n (object ^id B ...) :draw (...)))")
            else:
                for item in raw.items:
                    rep = self.repeat(item)
                    if rep is not None:
                        repeats.append(rep)
        require = []
        if ":require" in fields:
            if not isinstance(fields[":require"], SList):
                self.fail(fields[":require"], "expected a list of tests, e.g. ((< ?x 9.5))")
            else:
                require = [e for e in (self.expr(i) for i in fields[":require"].items) if e is not None]
        clearance = self.number(fields[":clearance"]) if ":clearance" in fields else None
        max_cycles, threshold = self.limits(fields)
        return ast.Family(
            name=node.items[1].text,
            world=world,
            draws=self.binds(fields.get(":draw")),
            entities=self.patterns(fields.get(":entities"), "expr"),
            repeats=tuple(repeats),
            require=tuple(require),
            clearance=None if clearance is None else float(clearance),
            goals=self.conditions(fields.get(":goals")),
            max_cycles=max_cycles,
            threshold=threshold,
            span=node.span,
        )

    def repeat(self, node: SExpr) -> ast.Repeat | None:
        if not isinstance(node, SList) or len(node.items) < 2:
            self.fail(node, "a repeat is (COUNT (type ^attr value ...) :draw (...))")
            return None
        count = self.expr(node.items[0])
        entity = self.pattern(node.items[1], "expr")
        fields = self.fields(node, "repeat", 2)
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
    if kind in ("concept", "skill", "process", "motive"):
        if isinstance(second, SList) and second.items and _is(second.items[0], "symbol"):
            return kind, second.items[0].text
        return None
    if kind == "control":
        if _is(second, "symbol") and len(node.items) > 2 and _is(node.items[2], "attribute"):
            return kind, f"{second.text} {node.items[2].text}"
        return None
    if kind in ("function", "scenario") and _is(second, "symbol"):
        return kind, second.text
    return None


def build(items: tuple[SExpr, ...], file: str, source: str | None = None) -> tuple[ast.Module, list[PugError]]:
    builder = Builder(file, source)
    module = builder.module(items)
    return module, builder.errors
