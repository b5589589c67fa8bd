"""The rules of the knowledge forms: functions, concepts, skills (their :control), processes
and motives, and the rules over the whole knowledge base (no recursive functions, no
concept defined through itself)."""

from __future__ import annotations

from collections.abc import Iterator

from pug import scope
from pug.check.rules import MISMATCH, RESERVED, Rules
from pug.errors import Span, did_you_mean
from pug.syntax import ast


class FormRules(Rules):
    """One `check_KEYWORD` a knowledge form, and the rules over the whole knowledge base."""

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

    # ------------------------------------------------------------ whole knowledge base
    def check_recursive_functions(self) -> None:
        graph: dict[str, list[str]] = {}
        for f in self.functions.values():
            graph[f.name] = [
                e.op for e in scope.subexpressions(f.body) if isinstance(e, ast.Call) and e.op in self.functions
            ]
        for first, path in _cycles(graph, {n: f.span for n, f in self.functions.items()}):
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
        for first, path in _cycles(graph, {n: c.span for n, c in self.concepts.items()}):
            cond = next(
                (x for x in self.concepts[first].conditions if scope.condition_pattern(x).type == path[1]), None
            )
            self.error(
                cond.span if cond is not None else self.concepts[first].span,
                f"cyclic concept definition: {' -> '.join(path)} (a concept may not depend on itself through :conditions)",
            )


def _cycles(graph: dict[str, list[str]], spans: dict[str, Span | None]) -> Iterator[tuple[str, list[str]]]:
    """Each cycle of `graph` once: its member written first, and a shortest cycle
    through that member (first -> ... -> first)."""
    for component in _sccs(graph):
        if len(component) == 1 and component[0] not in graph[component[0]]:
            continue
        first = min(component, key=lambda n: _order(spans[n]))
        yield first, _cycle_path(graph, first, set(component))


def _order(span: Span | None) -> tuple[str, int, int]:
    return (span.file, span.line, span.column) if span else ("", 0, 0)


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
