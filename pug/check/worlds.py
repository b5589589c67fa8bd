"""The rules of scenarios and families against their worlds: a known world, entities with
ids and the attributes their world declares (or that some knowledge uses), goals over
constant ids that can have a belief in the first state, processes that change
attributes no entity has, and a family's draws."""

from __future__ import annotations

from collections.abc import Iterable

from pug import scope
from pug.check.rules import Rules, _plural
from pug.errors import Span, closest, did_you_mean
from pug.syntax import ast
from pug.worlds import WORLDS, WorldInfo


class WorldRules(Rules):
    """`check_scenario` and `check_family`, and what they hold entities and goals to."""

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
            p = scope.condition_pattern(goal)
            self.predicate(p, "a family goal", allow_entities=False)
            for slot in p.slots:  # a draw stands for its value, a constant in each instance
                for e in scope.value_exprs(slot.value):
                    if isinstance(e, ast.Var) and e.name not in bound:
                        self.unbound(e, bound, "a family goal (it may name only :draw variables)")
                    elif isinstance(e, (ast.Call, ast.Cond)):
                        self.error(e.span, "a family goal holds constants and :draw variables, not expressions")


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
