"""The checker's state and its expression and scope rules: variables bound, operators
known with the right arity, `$` names only where they exist, predicates defined, and the
fields every form shares (:elements, :conditions, :binds, heads). The form rules
(`forms.py`) and the scenario and world rules (`worlds.py`) build on these."""

from __future__ import annotations

from collections.abc import Iterable

from pug import scope
from pug.errors import PugError, PugWarning, Span, did_you_mean
from pug.expr import PRIMITIVES
from pug.memory import KnowledgeBase
from pug.syntax import ast
from pug.syntax.forms import TABLES
from pug.worlds import WorldInfo

RANDOM_OPS = {"uniform": (2, 2), "integer": (2, 2), "choice": (1, None)}  # families only
MISMATCH = "$MISMATCH"
RESERVED = frozenset(PRIMITIVES) | {"cond"}  # operator names a `function` may not take


def _plural(n: int, word: str) -> str:
    if n == 1:
        return f"{n} {word}"
    return f"{n} {word[:-1]}ies" if word.endswith("y") else f"{n} {word}s"


class Rules:
    """What every rule reads (the knowledge base, the types it uses, what failed to
    load) and where errors and warnings go; the expression and scope rules."""

    def __init__(
        self,
        kb: KnowledgeBase,
        modules: Iterable[ast.Module] | None = None,
        *,
        broken: set[tuple[str, str]] | frozenset = frozenset(),
        incomplete: bool = False,
    ) -> None:
        self.kb = kb
        loaded: list[ast.Form] = []
        for name in TABLES:
            table = getattr(kb, name)
            loaded.extend(table.values() if isinstance(table, dict) else table)
        forms = loaded if modules is None else [f for m in modules for f in m.forms]
        self.forms = forms
        self.broken = broken
        self.incomplete = incomplete
        self.errors: list[PugError] = []
        self.warnings: list[PugError] = []
        self._unbound_seen: set[str] = set()
        self._first_state: list[tuple[ast.Scenario, WorldInfo, dict]] = []  # scenarios whose entities are sound
        self.concepts = kb.concepts
        self.functions = kb.functions
        # entity type -> where first used: in :elements, or (declared) in a scenario's
        # :entities or a control declaration
        self.entity_types: dict[str, Span | None] = {}
        self.declared_types: dict[str, Span | None] = {}
        # the types come from everything loaded, so that forms checked on their own (a
        # learned skill) know the types their knowledge base and scenario use
        for form in (*forms, *loaded):
            if isinstance(form, (ast.Concept, ast.Skill, ast.Process, ast.Motive)):
                for p in form.elements:
                    self.entity_types.setdefault(p.type, p.span)
            elif isinstance(form, ast.Scenario):
                for p in form.entities:
                    self.declared_types.setdefault(p.type, p.span)
            elif isinstance(form, ast.Family):
                for p in (*form.entities, *(r.entity for r in form.repeats)):
                    self.declared_types.setdefault(p.type, p.span)
            elif isinstance(form, ast.Control):
                self.declared_types.setdefault(form.entity, form.span)
        for name, span in self.declared_types.items():
            self.entity_types.setdefault(name, span)
        self.declared: dict[str, list[str]] = {}  # entity type -> declared control attributes
        for entity, attr in kb.controls:
            self.declared.setdefault(entity, []).append(attr)
        self._operators = sorted(set(PRIMITIVES) | set(self.functions))
        self._random_ok = False  # (uniform ...) and friends, inside families only

    # ------------------------------------------------------------ reporting
    def error(self, span: Span | None, message: str) -> None:
        source = self.kb.sources.get(span.file) if span is not None else None
        self.errors.append(PugError(span, message, source=source))

    def warn(self, span: Span | None, message: str) -> None:
        source = self.kb.sources.get(span.file) if span is not None else None
        self.warnings.append(PugWarning(span, message, source=source))

    def missing_ok(self, kind: str, name: str) -> bool:
        """Whether an undefined name may just be one whose definition failed to load."""
        return self.incomplete or (kind, name) in self.broken

    # ------------------------------------------------------------ expressions
    def expr(self, expr: ast.Expr, bound: set[str], where: str, *, mismatch: bool = False) -> None:
        """Check one expression: variables bound, operators known with the right arity,
        architecture values ($MISMATCH) only where they exist."""
        for e in scope.subexpressions(expr):
            if isinstance(e, ast.Var):
                if e.name not in bound:
                    self.unbound(e, bound, where)
            elif isinstance(e, ast.Sym):
                self.symbol(e, mismatch)
            elif isinstance(e, ast.Call):
                self.call(e)

    def numeric(self, expr: ast.Expr, where: str) -> None:
        """A value that must come out a number (a :veracity, a motive's :function) is
        not a string or a list, nor is any result a cond clause can give."""
        if isinstance(expr, ast.Cond):
            for clause in expr.clauses:
                self.numeric(clause.value, where)
        elif isinstance(expr, (ast.Str, ast.Tuple)):
            shown = "a string" if isinstance(expr, ast.Str) else "a list"
            self.error(expr.span, f"{where} is {shown}: it must be a numeric expression")

    def unbound(self, var: ast.Var, bound: set[str], where: str) -> None:
        if var.name in self._unbound_seen:
            return
        self._unbound_seen.add(var.name)
        hint = did_you_mean("?" + var.name, ["?" + b for b in bound])
        self.error(var.span, f"unbound variable ?{var.name} in {where}{hint}")

    def symbol(self, sym: ast.Sym, mismatch: bool) -> None:
        if not sym.name.startswith("$"):
            return
        if sym.name == MISMATCH:
            if not mismatch:
                self.error(
                    sym.span, "$MISMATCH (the error signal 1 - V of a skill's target) exists only in a skill's :control"
                )
            return
        hint = did_you_mean(sym.name, [MISMATCH])
        self.error(sym.span, f"unknown architecture value '{sym.name}'; the only one is $MISMATCH{hint}")

    def call(self, call: ast.Call) -> None:
        span = call.op_span or call.span
        if self._random_ok and call.op in RANDOM_OPS:
            lo, hi = RANDOM_OPS[call.op]
            if len(call.args) < lo or (hi is not None and len(call.args) > hi):
                self.error(span, f"({call.op} ...) takes {lo if hi == lo else f'at least {lo}'} arguments")
            return
        if call.op in PRIMITIVES:
            lo, hi = PRIMITIVES[call.op]
            n = len(call.args)
            if n < lo or (hi is not None and n > hi):
                if hi is None:
                    wanted = f"at least {_plural(lo, 'argument')}"
                elif lo == hi:
                    wanted = _plural(lo, "argument")
                else:
                    wanted = f"{lo} to {hi} arguments"
                self.error(span, f"wrong number of arguments: '{call.op}' takes {wanted}, not {n}")
            return
        function = self.functions.get(call.op)
        if function is not None:
            if len(call.args) != len(function.params):
                params = " ".join("?" + p for p in function.params)
                self.error(
                    span,
                    f"wrong number of arguments: function '{call.op}' takes "
                    f"{_plural(len(function.params), 'argument')} ({params}), not {len(call.args)}",
                )
            return
        if self.missing_ok("function", call.op):
            return
        self.error(span, f"unknown function '{call.op}'{did_you_mean(call.op, self._operators)}")

    def value(self, value: ast.Value, bound: set[str], where: str, *, mismatch: bool = False) -> None:
        if isinstance(value, ast.Tuple):
            for item in value.items:
                self.expr(item, bound, where, mismatch=mismatch)
        else:
            self.expr(value, bound, where, mismatch=mismatch)

    def match_symbols(self, pattern: ast.Pattern) -> None:
        """Constants in a pattern that is matched: only `$` names need a look."""
        for slot in pattern.slots:
            for e in scope.value_exprs(slot.value):
                if isinstance(e, ast.Sym):
                    self.symbol(e, False)

    # ------------------------------------------------------------ shared fields
    def elements(self, patterns: tuple[ast.Pattern, ...], bound: set[str]) -> None:
        for p in patterns:
            if p.type in self.concepts:
                self.error(
                    p.span,
                    f"'{p.type}' is a concept, but :elements match entities (percepts); "
                    f"put concept instances in :conditions",
                )
            self.match_symbols(p)
            bound.update(scope.pattern_vars(p))

    def conditions(self, conditions: tuple[ast.Condition, ...], bound: set[str]) -> None:
        for c in conditions:
            p = scope.condition_pattern(c)
            self.predicate(p, ":conditions", allow_entities=True)
            self.match_symbols(p)
        for p in scope.positive(conditions):
            bound.update(scope.pattern_vars(p))

    def predicate(self, p: ast.Pattern, where: str, *, allow_entities: bool) -> None:
        name = p.type
        if name in self.concepts:
            return
        if name in self.entity_types:
            if not allow_entities:
                self.error(p.span, f"{where} must be a concept instance, but '{name}' is an entity type")
            return
        if self.missing_ok("concept", name):
            return
        candidates = list(self.concepts) + (list(self.entity_types) if allow_entities else [])
        what = "no concept defines it and it is not an entity type" if allow_entities else "no concept defines it"
        self.error(p.span, f"undefined predicate '{name}' in {where}: {what}{did_you_mean(name, candidates)}")

    def binds(self, binds: tuple[ast.Bind, ...], bound: set[str]) -> None:
        for b in binds:
            self.expr(b.expr, bound, ":binds")
            if b.var in bound:
                self.error(b.span, f"?{b.var} is already bound; :binds must introduce a new variable")
            bound.add(b.var)

    def head_args(self, head: ast.Head, bound: set[str], kind: str) -> None:
        for arg in head.args:
            if isinstance(arg, ast.Var) and arg.name not in bound and arg.name not in self._unbound_seen:
                self._unbound_seen.add(arg.name)
                hint = did_you_mean("?" + arg.name, ["?" + b for b in bound])
                self.error(
                    arg.span,
                    f"unbound variable ?{arg.name} in the {kind}'s head: head arguments must "
                    f"appear in :elements or :conditions{hint}",
                )

    def id_required(self, p: ast.Pattern, where: str) -> bool:
        if p.get("id") is None:
            self.error(p.span, f"{where} needs ^id to say which entity it is about")
            return False
        return True
