"""`pug check`: load files and validate their knowledge, reporting every error.

Loading (pug/syntax/loader.py) finds what is wrong with the text and its structure:
syntax, unknown or missing fields, bad numbers, include cycles, missing includes,
duplicate definitions. The `Checker` then validates the meaning of what loaded, each
rule naming the exact place it was broken (docs/language.md, "What `pug check`
checks", is the reference):

* variables: every variable an expression, a head or a :target uses is bound: by an
  :elements pattern, a :conditions pattern not inside (not ...), an earlier :binds,
  a motive's head (matched against beliefs), or a skill's :target ^id (matched against
  the goal it serves). Head arguments of skills and processes are *not* binders: they
  name what the :elements bind. A function body uses only its parameters.
* names: a :conditions predicate is a concept or an entity type (a type used in some
  :elements, a scenario's :entities or a control declaration); a :target, a motive's
  head and a scenario goal are concepts; an operator is a primitive of pug/expr.py or a
  `function`, called with the right number of arguments; every skill :control
  attribute is declared by (control TYPE ^attr :max M). Near misses get a "did you mean".
* structure: no recursive functions, no concept defined through itself via :conditions,
  $MISMATCH only in a skill's :control, a scenario's world is known, and its goals are
  concept instances over constant ids.

A name left undefined because its own definition had an error (or because a whole file
could not be read) is not reported again where it is used.
"""

from __future__ import annotations

from collections.abc import Iterable

from pug import scope
from pug.errors import PugError, PugWarning, Span, closest, did_you_mean
from pug.expr import PRIMITIVES
from pug.memory import KnowledgeBase
from pug.syntax import ast
from pug.syntax.forms import TABLES, form_of
from pug.syntax.loader import Loader
from pug.worlds import WORLDS, WorldInfo

RANDOM_OPS = {"uniform": (2, 2), "integer": (2, 2), "choice": (1, None)}  # families only
MISMATCH = "$MISMATCH"
RESERVED = frozenset(PRIMITIVES) | {"cond"}  # operator names a `function` may not take


def check_files(
    files: Iterable[str], warnings: list[PugError] | None = None, *, each: bool = False
) -> tuple[list[PugError], dict[str, str]]:
    """Load the files together into one knowledge base (with their includes), as
    `pug run SCENARIO --kb ...` does, and check it; `each`: check every file on its own
    instead. Every error found, each once even when several files include the same
    one, and the texts they point into. Warnings (PugWarning) are appended to
    `warnings` when given."""
    files = [str(f) for f in files]
    errors: list[PugError] = []
    sources: dict[str, str] = {}
    seen: set[tuple[Span | None, str]] = set()
    for group in [[f] for f in files] if each else [files]:
        loader = Loader()
        for name in group:
            loader.load(name)
        sources.update(loader.kb.sources)
        found = list(loader.errors)
        checker = Checker(loader.kb, loader.modules, broken=loader.broken, incomplete=loader.incomplete)
        found += checker.run()
        for name in group:
            found += _no_forms(name, loader, found)
        for error in _ordered(found + checker.warnings, loader.kb.files):
            key = (error.span, error.message)
            if key not in seen:
                seen.add(key)
                if isinstance(error, PugWarning):
                    if warnings is not None:
                        warnings.append(error)
                else:
                    errors.append(error)
    return errors, sources


def check_kb(kb: KnowledgeBase, modules: Iterable[ast.Module] | None = None) -> list[PugError]:
    """The semantic errors of a knowledge base (e.g. one the learner extended)."""
    return Checker(kb, modules).run()


def check_or_raise(files) -> None:
    from pug.errors import PugErrors

    errors, _ = check_files(files)
    if errors:
        raise PugErrors(errors)


def _no_forms(name: str, loader: Loader, found: list[PugError]) -> list[PugError]:
    """A file named to `pug check` that holds no forms at all is an error (an empty or
    comment-only file is almost always the wrong file)."""
    module = next((m for m in loader.modules if m.file == name), None)
    if module is None or module.forms:
        return []
    if any(e.span is not None and e.span.file == name for e in found):
        return []
    return [PugError(Span(name, 1, 1), "file holds no forms", source=loader.kb.sources.get(name))]


def _ordered(errors: list[PugError], files: list[str]) -> list[PugError]:
    rank = {f: i for i, f in enumerate(files)}

    def key(e: PugError):
        if e.span is None:
            return (2, 0, 0, 0)
        return (0 if e.span.file in rank else 1, rank.get(e.span.file, 0), e.span.line, e.span.column)

    return sorted(errors, key=key)


# ---------------------------------------------------------------- helpers over the AST


def _plural(n: int, word: str) -> str:
    if n == 1:
        return f"{n} {word}"
    return f"{n} {word[:-1]}ies" if word.endswith("y") else f"{n} {word}s"


def _sccs(graph: dict[str, list[str]]) -> list[list[str]]:
    """Strongly connected components (Tarjan, iterative), each in discovery order."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(graph[root]))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, it = work[-1]
            advanced = False
            for nxt in it:
                if nxt not in graph:
                    continue
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(graph[nxt])))
                    advanced = True
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            if advanced:
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                out.append(component[::-1])
    return out


def _cycle_path(graph: dict[str, list[str]], start: str, members: set[str]) -> list[str]:
    """A shortest cycle through `start` inside one component: start -> ... -> start."""
    previous: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt_frontier = []
        for node in frontier:
            for nxt in graph.get(node, ()):
                if nxt not in members:
                    continue
                if nxt == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(previous[path[-1]])
                    return [*reversed(path), start]
                if nxt not in previous:
                    previous[nxt] = node
                    nxt_frontier.append(nxt)
        frontier = nxt_frontier
    return [start, start]


# ---------------------------------------------------------------- the checker


class Checker:
    """Semantic validation of loaded knowledge; `run()` returns every error found."""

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

    def run(self) -> list[PugError]:
        for form in self.forms:
            self._unbound_seen: set[str] = set()  # each unbound variable once per form
            spec = form_of(form)
            check = getattr(self, f"check_{spec.keyword}", None) if spec is not None else None
            if check is not None:  # includes and controls have nothing to check here
                check(form)
        self.check_recursive_functions()
        self.check_concept_cycles()
        self.check_changed_attributes()
        return self.errors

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

    # ------------------------------------------------------------ forms
    def check_function(self, f: ast.Function) -> None:
        if f.name in RESERVED:
            self.error(f.span, f"function '{f.name}' has the name of a primitive; choose another name")
        params = set(f.params)
        for e in scope.subexpressions(f.body):
            if isinstance(e, ast.Var) and e.name not in params:
                if e.name in self._unbound_seen:
                    continue
                self._unbound_seen.add(e.name)
                hint = did_you_mean("?" + e.name, ["?" + p for p in f.params])
                self.error(
                    e.span,
                    f"unbound variable ?{e.name} in function '{f.name}': a body may use only its parameters{hint}",
                )
            elif isinstance(e, ast.Sym):
                self.symbol(e, False)
            elif isinstance(e, ast.Call):
                self.call(e)

    def check_concept(self, c: ast.Concept) -> None:
        bound: set[str] = set()
        self.elements(c.elements, bound)
        self.conditions(c.conditions, bound)
        self.binds(c.binds, bound)
        if c.veracity is not None:
            self.expr(c.veracity, bound, ":veracity")
            self.numeric(c.veracity, ":veracity")
        for slot in c.head.slots:
            self.value(slot.value, bound, "the concept's head")
        if c.name in self.declared_types:
            where = self.declared_types[c.name]
            at = f" (used as one at {where})" if where else ""
            self.error(c.head.span, f"concept '{c.name}' has the name of an entity type{at}")

    def check_skill(self, s: ast.Skill) -> None:
        bound: set[str] = set()
        self.elements(s.elements, bound)
        self.conditions(s.conditions, bound)
        target = None
        if s.target is not None:
            target = scope.condition_pattern(s.target)
            # matched against the goal the skill is retrieved for
            bound.update(scope.id_vars(target.get("id")))
        self.head_args(s.head, bound, "skill")
        self.binds(s.binds, bound)
        for p in s.control:
            self.control(p, bound)
        if target is not None:
            self.predicate(target, "the :target", allow_entities=False)
            if self.id_required(target, "the :target"):
                for slot in target.slots:
                    self.value(slot.value, bound, ":target")

    def control(self, p: ast.Pattern, bound: set[str]) -> None:
        has_id = self.id_required(p, "a :control pattern")
        attrs = [slot for slot in p.slots if slot.attr != "id"]
        if has_id and not attrs:
            self.error(p.span, "a :control pattern names no control attribute, e.g. (robot ^id ?r ^move-rate +)")
        for slot in p.slots:
            if slot.attr == "id":
                self.value(slot.value, bound, ":control")
                continue
            if (p.type, slot.attr) not in self.kb.controls and not self.missing_ok("control", f"{p.type} ^{slot.attr}"):
                declared = self.declared.get(p.type, [])
                if declared:
                    hint = did_you_mean("^" + slot.attr, ["^" + a for a in declared])
                else:
                    hint = did_you_mean(f"{p.type} ^{slot.attr}", [f"{t} ^{a}" for t, a in self.kb.controls])
                self.error(
                    slot.span,
                    f"control attribute ^{slot.attr} of '{p.type}' is not declared: "
                    f"it needs (control {p.type} ^{slot.attr} :max M){hint}",
                )
            v = slot.value
            if isinstance(v, ast.Sym) and v.name in ("+", "-"):
                continue  # a qualitative sign (paper §3.1)
            if isinstance(v, (ast.Sym, ast.Str, ast.Tuple)) and not (isinstance(v, ast.Sym) and v.name == MISMATCH):
                shown = f"'{v.name}'" if isinstance(v, ast.Sym) else "a string" if isinstance(v, ast.Str) else "a list"
                hint = did_you_mean(v.name, ["+", "-"]) if isinstance(v, ast.Sym) else ""
                self.error(
                    v.span or slot.span,
                    f"control value of ^{slot.attr} is {shown}: it must be + or - (a qualitative control) "
                    f"or a numeric expression{hint}",
                )
                continue
            self.value(v, bound, ":control", mismatch=True)

    def check_process(self, p: ast.Process) -> None:
        bound: set[str] = set()
        self.elements(p.elements, bound)
        self.conditions(p.conditions, bound)
        self.head_args(p.head, bound, "process")
        self.binds(p.binds, bound)
        for change in p.changes:
            if change.type not in self.entity_types and not self.incomplete:
                hint = did_you_mean(change.type, list(self.entity_types))
                self.error(change.span, f"unknown entity type '{change.type}' in :changes{hint}")
            self.id_required(change, "a :changes pattern")
            for slot in change.slots:
                self.value(slot.value, bound, ":changes")

    def check_motive(self, m: ast.Motive) -> None:
        bound: set[str] = set()
        head = m.head
        if head.type not in self.concepts and not self.missing_ok("concept", head.type):
            hint = did_you_mean(head.type, list(self.concepts))
            self.error(
                head.span, f"undefined predicate '{head.type}' in the motive's head: no concept defines it{hint}"
            )
        self.match_symbols(head)
        bound.update(scope.pattern_vars(head))  # matched against beliefs
        self.elements(m.elements, bound)
        self.conditions(m.conditions, bound)
        self.binds(m.binds, bound)
        if m.function is not None:
            self.expr(m.function, bound, ":function")
            self.numeric(m.function, "a motive's :function")

    def known_world(self, form: ast.Scenario | ast.Family) -> WorldInfo | None:
        world = WORLDS.get(form.world)
        if world is None:
            names = tuple(WORLDS)
            self.error(
                form.world_span or form.span,
                f"unknown world '{form.world}': :world is {' or '.join(names)}{did_you_mean(form.world, names)}",
            )
        return world

    def check_scenario(self, s: ast.Scenario) -> None:
        count = len(self.errors)
        world = self.known_world(s)
        ids: dict[object, Span | None] = {}
        for entity in s.entities:
            ident = entity.get("id")
            if ident is None:
                self.error(entity.span, "an entity needs ^id, e.g. (robot ^id R1 ...)")
                continue
            key = _constant(ident)
            if key in ids:
                first = ids[key]
                self.error(
                    entity.span, f"two entities have ^id {_show(ident)} (first at {first or 'unknown location'})"
                )
            else:
                ids[key] = entity.span
        for goal in s.goals:
            p = scope.condition_pattern(goal)
            self.predicate(p, "a scenario goal", allow_entities=False)
            ident = p.get("id")
            if ident is None:
                self.error(
                    p.span, "a scenario goal needs ^id naming the entities it is about, e.g. (robot-at ^id (R1 O1))"
                )
            for slot in p.slots:
                for e in scope.value_exprs(slot.value):
                    if isinstance(e, ast.Var):
                        self.error(
                            e.span, f"a scenario goal must be a concept instance with constant ids, not ?{e.name}"
                        )
                    elif isinstance(e, (ast.Call, ast.Cond)):
                        self.error(e.span, "a scenario goal must be a concept instance with constant ids")
            if ident is not None and ids:
                for item in ident.items if isinstance(ident, ast.Tuple) else (ident,):
                    if isinstance(item, ast.Sym) and item.name not in ids:
                        hint = did_you_mean(item.name, [str(i) for i in ids])
                        self.error(item.span, f"goal names '{item.name}', which no entity in :entities has{hint}")
        if world is None or len(self.errors) > count:
            return
        warned = len(self.warnings)
        if not self.world_entities(s.entities, world) or world.percepts is None:
            return  # one mistake, one error: no goal is judged against entities already wrong
        first = world.percepts(s, self.kb)
        if len(self.warnings) == warned:  # entities warned of say nothing sure of what processes change
            self._first_state.append((s, world, first))
        for goal in s.goals:
            if isinstance(goal, ast.Pattern) and goal.type in self.concepts:
                ids = [_constant(i) for i in _id_items(goal.get("id"))]
                reason = self.why_no_belief(goal.type, ids, first, world, frozenset())
                if reason is not None:
                    self.error(goal.span, f"goal {_text(goal)} can have no belief in the initial state: {reason}")

    # ------------------------------------------------------------ scenarios and their worlds
    def world_entities(self, entities: Iterable[ast.Pattern], world: WorldInfo) -> bool:
        """Hold entities (a scenario's, or a family's whose values may be expressions of
        its draws) to what their world declares; True when they pass."""
        count = len(self.errors)
        if world.types is None:
            if world.known is not None:
                self.known_entities(entities, world)
            return len(self.errors) == count
        names = [t.name for t in world.types]
        for entity in entities:
            etype = world.entity_type(entity.type)
            if etype is None:
                self.error(
                    entity.span,
                    f"{world.name} has no entity type '{entity.type}' (its entities are "
                    f"{' and '.join(names)}){did_you_mean(entity.type, names)}",
                )
                continue
            ident = entity.get("id")
            label = f"{entity.type} {_show(ident)}" if ident is not None else f"this {entity.type}"
            allowed = [a.name for a in etype.attributes]
            meant: set[str] = set()  # misspelt attributes' likely names: not also reported missing
            for slot in entity.slots:
                attr = etype.attribute(slot.attr)
                if attr is None:
                    near = closest(slot.attr, allowed)
                    if near is not None:
                        meant.add(near)
                    hint = f" (did you mean ^{near}?)" if near else ""
                    self.error(
                        slot.span,
                        f"unknown attribute ^{slot.attr} of {_a(entity.type)} in {world.name}{hint}; "
                        f"{_a(entity.type)} takes {', '.join('^' + a for a in allowed)}",
                    )
                    continue
                if not isinstance(slot.value, (ast.Num, ast.Sym, ast.Str, ast.Tuple)):
                    continue  # a family's expression: its value is known only when drawn
                problem = attr.problem(_constant(slot.value))
                if problem is not None:
                    self.error(slot.value.span or slot.span, f"{label}: {problem}")
            given = {slot.attr for slot in entity.slots}
            missing = [a for a in etype.required if a not in given and a not in meant and a != "id"]
            if missing:
                self.error(
                    entity.span,
                    f"{label} has no {_and(['^' + m for m in missing])}: {_a(entity.type)} in {world.name} "
                    f"needs {_and(['^' + r for r in etype.required])}",
                )
        return len(self.errors) == count

    def known_entities(self, entities: Iterable[ast.Pattern], world: WorldInfo) -> None:
        """A world that takes entities as listed (process): warn of types and attributes no
        knowledge mentions, which are most likely misspelt."""
        known = world.known(self.kb)
        for entity in entities:
            attrs = known.get(entity.type)
            if attrs is None:
                hint = did_you_mean(entity.type, list(known))
                self.warn(entity.span, f"no knowledge mentions entity type '{entity.type}'{hint}")
                continue
            for slot in entity.slots:
                if slot.attr != "id" and slot.attr not in attrs:
                    near = closest(slot.attr, attrs)
                    hint = f" (did you mean ^{near}?)" if near else ""
                    self.warn(slot.span, f"no knowledge uses ^{slot.attr} of {_a(entity.type)}{hint}")

    def why_no_belief(self, name: str, ids: list, state: dict, world: WorldInfo, seen: frozenset) -> str | None:
        """Why concept `name` can have no instance about entities `ids` in `state` (the
        first percepts), or None when it may. Only what cannot change is judged: entity
        types, ^id, constants in patterns and attributes an entity lacks."""
        concept = self.concepts.get(name)
        if concept is None or name in seen:
            return None
        heads = _id_items(concept.head.get("id"))
        if len(heads) != len(ids):
            return f"it names {_plural(len(ids), 'entity')}, but {name}'s head has {len(heads)} in its ^id"
        env: dict[str, object] = {}
        for h, value in zip(heads, ids, strict=True):
            if isinstance(h, ast.Var):
                env[h.name] = value
            elif _constant(h) != value:
                return f"{name}'s head has ^id {_show(h)} there, not {value}"
        percepts = [*concept.elements, *(p for p in scope.positive(concept.conditions) if p.type not in self.concepts)]
        for pattern in percepts:
            reason = self.why_no_match(pattern, env, state, world)
            if reason is not None:
                return f"{name}'s element {_text(pattern)} {reason}"
        for p in scope.positive(concept.conditions):
            if p.type not in self.concepts:
                continue
            items = _id_items(p.get("id"))
            if items and all(not isinstance(i, ast.Var) or i.name in env for i in items):
                sub = [env[i.name] if isinstance(i, ast.Var) else _constant(i) for i in items]
                reason = self.why_no_belief(p.type, sub, state, world, seen | {name})
                if reason is not None:
                    return f"{name} needs {_text(p)}, and {reason}"
        return None

    def why_no_match(self, pattern: ast.Pattern, env: dict, state: dict, world: WorldInfo) -> str | None:
        rows = state.get(pattern.type, [])
        ident = pattern.get("id")
        wanted = None
        if isinstance(ident, ast.Var) and ident.name in env:
            wanted = env[ident.name]
        elif isinstance(ident, (ast.Num, ast.Sym, ast.Str)):
            wanted = _constant(ident)
        if wanted is not None:
            rows = [r for r in rows if r.get("id") == wanted]
            if not rows:
                other = next((t for t, rs in state.items() for r in rs if r.get("id") == wanted), None)
                if other is not None:
                    return f"needs {wanted} to be {_a(pattern.type)}, but {wanted} is {_a(other)}"
                return f"needs {_a(pattern.type)} {wanted}, and there is none"
        if not rows:
            return f"needs {_a(pattern.type)}, and the scenario has none"
        reasons = [_mismatch(pattern, row, world) for row in rows]
        if all(reasons):
            return f"matches no {pattern.type}: {rows[0].get('id')} {reasons[0]}"
        good = [row for row, why in zip(rows, reasons, strict=True) if why is None]
        if isinstance(ident, ast.Var) and ident.name not in env and len(good) == 1:
            env[ident.name] = good[0].get("id")
        return None

    def check_changed_attributes(self) -> None:
        """A process that changes an attribute no entity of its type has (in the first state
        of every sound scenario loaded) changes nothing: warn."""
        if not self._first_state:
            return
        have: dict[str, set[str]] = {}
        for _scenario, _world, state in self._first_state:
            for etype, rows in state.items():
                for row in rows:
                    have.setdefault(etype, set()).update(row)
        for process in self.kb.processes.values():
            for change in process.changes:
                attrs = have.get(change.type)
                if attrs is None:
                    continue
                for slot in change.slots:
                    if slot.attr != "id" and slot.attr not in attrs:
                        near = closest(slot.attr, attrs - {"id"})
                        hint = f" (did you mean ^{near}?)" if near else ""
                        self.warn(
                            slot.span,
                            f"process '{process.name}' changes ^{slot.attr} of {_a(change.type)}, "
                            f"but no {change.type} in the scenarios loaded has it{hint}",
                        )

    def check_family(self, f: ast.Family) -> None:
        """A family: draws in order, entity values over draws, known world and goals, its
        entities (and repeated ones) what the world declares."""
        world = self.known_world(f)
        if world is not None:
            self.world_entities([*f.entities, *(r.entity for r in f.repeats)], world)
        self._random_ok = True
        try:
            bound: set[str] = set()
            self.binds(f.draws, bound)
            for entity in f.entities:
                for slot in entity.slots:
                    self.value(slot.value, bound, "an entity of this family")
            for rep in f.repeats:
                self.expr(rep.count, bound, "a :repeat count")
                inner = bound | {"i"}
                self.binds(rep.draws, inner)
                for slot in rep.entity.slots:
                    self.value(slot.value, inner, "a repeated entity")
            for test in f.require:
                self.expr(test, bound, ":require")
        finally:
            self._random_ok = False
        for goal in f.goals:
            self.predicate(scope.condition_pattern(goal), "a family goal", allow_entities=False)

    # ------------------------------------------------------------ whole knowledge base
    def check_recursive_functions(self) -> None:
        graph: dict[str, list[str]] = {}
        for f in self.functions.values():
            graph[f.name] = [
                e.op for e in scope.subexpressions(f.body) if isinstance(e, ast.Call) and e.op in self.functions
            ]
        for component in _sccs(graph):
            name = component[0]
            if len(component) == 1 and name not in graph[name]:
                continue
            members = set(component)
            first = min(component, key=lambda n: _order(self.functions[n].span))
            path = _cycle_path(graph, first, members)
            body = self.functions[first].body
            call = next((e for e in scope.subexpressions(body) if isinstance(e, ast.Call) and e.op == path[1]), None)
            self.error(
                (call.op_span or call.span) if call is not None else self.functions[first].span,
                f"recursive function: {' -> '.join(path)} (functions may not call themselves, directly or not)",
            )

    def check_concept_cycles(self) -> None:
        graph: dict[str, list[str]] = {}
        for c in self.concepts.values():
            graph[c.name] = [
                scope.condition_pattern(x).type
                for x in c.conditions
                if scope.condition_pattern(x).type in self.concepts
            ]
        for component in _sccs(graph):
            name = component[0]
            if len(component) == 1 and name not in graph[name]:
                continue
            members = set(component)
            first = min(component, key=lambda n: _order(self.concepts[n].span))
            path = _cycle_path(graph, first, members)
            cond = next(
                (x for x in self.concepts[first].conditions if scope.condition_pattern(x).type == path[1]), None
            )
            self.error(
                cond.span if cond is not None else self.concepts[first].span,
                f"cyclic concept definition: {' -> '.join(path)} (a concept may not depend on itself through :conditions)",
            )


def _order(span: Span | None) -> tuple[str, int, int]:
    return (span.file, span.line, span.column) if span else ("", 0, 0)


def _constant(value: ast.Value) -> object:
    if isinstance(value, ast.Tuple):
        return tuple(_constant(v) for v in value.items)
    if isinstance(value, (ast.Num, ast.Str)):
        return value.value
    if isinstance(value, ast.Sym):
        return value.name
    return value


def _show(value: ast.Value) -> str:
    if isinstance(value, ast.Tuple):
        return "(" + " ".join(_show(v) for v in value.items) + ")"
    c = _constant(value)
    return str(c)


def _id_items(value: ast.Value | None) -> tuple[ast.Expr, ...]:
    if value is None:
        return ()
    return value.items if isinstance(value, ast.Tuple) else (value,)


def _mismatch(pattern: ast.Pattern, row: dict, world: WorldInfo) -> str | None:
    """Why a percept pattern cannot match this entity, whatever its numbers: an attribute
    it lacks, or a constant it does not have."""
    etype = world.entity_type(pattern.type)
    for slot in pattern.slots:
        if slot.attr == "id":
            continue
        if slot.attr not in row:
            hidden = etype is not None and slot.attr in etype.hidden
            note = f" ({world.name} does not let the agent perceive it)" if hidden else ""
            return f"has no ^{slot.attr}{note}"
        v = slot.value
        if isinstance(v, (ast.Num, ast.Sym, ast.Str)) and _constant(v) != row[slot.attr]:
            return f"has ^{slot.attr} {row[slot.attr]}, not {_show(v)}"
    return None


def _text(p: ast.Pattern) -> str:
    """A pattern as written, for messages: (robot-at ^id (R1 O1))."""
    parts = [p.type]
    for slot in p.slots:
        parts += ["^" + slot.attr, _show_value(slot.value)]
    return "(" + " ".join(parts) + ")"


def _show_value(v: ast.Value) -> str:
    if isinstance(v, ast.Tuple):
        return "(" + " ".join(_show_value(i) for i in v.items) + ")"
    if isinstance(v, ast.Var):
        return "?" + v.name
    if isinstance(v, (ast.Num, ast.Sym, ast.Str)):
        return _show(v)
    return "(...)"


def _a(noun: str) -> str:
    return ("an " if noun[:1] in "aeiou" else "a ") + noun


def _and(words: list[str]) -> str:
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]
