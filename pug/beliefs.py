"""Belief processing (paper §2.2): match concepts against percepts and beliefs and
infer beliefs, each with a veracity in [0, 1]; match motives to give utilities.

Conjunction rule (docs/semantics.md): a belief's veracity is the minimum of its own
:veracity expression (1 when absent) and the veracities of its :conditions, where a
negated condition (not C) counts 1 - V(C), and 1 when no belief C exists. When several
matches yield the same belief, the highest veracity wins (alternative derivations).
Concepts are inferred in dependency order, so concepts over concepts see their inputs.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

from pug import scope
from pug.errors import PugError
from pug.expr import Compiled, FunctionLibrary, compile_expr
from pug.joins import GeneratedCodeError, Layer, layout_key
from pug.memory import KnowledgeBase
from pug.syntax import ast

Percepts = dict[str, list[dict]]  # entity type -> attribute dicts (each with "id")

_BIND, _CONST, _TUPLE = 0, 1, 2


@dataclass(slots=True)
class Belief:
    predicate: str
    id: object  # a constant, or a tuple of constants for ^id (?r ?o)
    slots: dict  # head attributes, "id" included
    veracity: float
    utility: float = 0.0

    @property
    def key(self) -> tuple[str, object]:
        return (self.predicate, self.id)

    def text(self) -> str:
        return belief_text(self.predicate, self.id)


def belief_text(predicate: str, ident: object) -> str:
    if isinstance(ident, tuple):
        return f"({predicate} ^id ({' '.join(map(str, ident))}))"
    return f"({predicate} ^id {ident})"


@dataclass(slots=True)
class BeliefState:
    """Percepts and the beliefs inferred from them: predicate -> id -> Belief."""

    percepts: Percepts
    beliefs: dict[str, dict[object, Belief]] = field(default_factory=dict)
    layer: Layer | None = None  # the specialised code that inferred it (its entities' layout)
    valued: list[Belief] | None = None  # its beliefs with a utility, once a simulator asked

    def get(self, predicate: str, ident: object) -> Belief | None:
        table = self.beliefs.get(predicate)
        return table.get(ident) if table else None

    def veracity(self, predicate: str, ident: object) -> float:
        b = self.get(predicate, ident)
        return b.veracity if b else 0.0

    def all(self) -> Iterator[Belief]:
        for table in self.beliefs.values():
            yield from table.values()

    def utility(self) -> float:
        return sum(b.utility for b in self.all())


# ---------------------------------------------------------------- compiled patterns


class CPattern:
    """A pattern compiled to a list of attribute tests."""

    __slots__ = ("type", "tests", "pattern", "id_vars")

    def __init__(self, pattern: ast.Pattern) -> None:
        self.pattern = pattern
        self.type = pattern.type
        tests = []
        for slot in pattern.slots:
            v = slot.value
            if isinstance(v, ast.Var):
                tests.append((slot.attr, _BIND, v.name))
            elif isinstance(v, ast.Tuple):
                items = tuple((True, i.name) if isinstance(i, ast.Var) else (False, _constant(i)) for i in v.items)
                tests.append((slot.attr, _TUPLE, items))
            else:
                tests.append((slot.attr, _CONST, _constant(v)))
        self.tests = tuple(tests)
        idv = pattern.get("id")
        self.id_vars = idv

    def match(self, attrs: Mapping, env: dict) -> dict | None:
        new = env
        copied = False
        for attr, op, arg in self.tests:
            if attr not in attrs:
                return None
            value = attrs[attr]
            if op == _BIND:
                if arg in new:
                    if new[arg] != value:
                        return None
                else:
                    if not copied:
                        new = dict(new)
                        copied = True
                    new[arg] = value
            elif op == _CONST:
                if value != arg:
                    return None
            else:
                values = value if isinstance(value, tuple) else (value,)
                if len(values) != len(arg):
                    return None
                for (is_var, item), val in zip(arg, values, strict=True):
                    if is_var:
                        if item in new:
                            if new[item] != val:
                                return None
                        else:
                            if not copied:
                                new = dict(new)
                                copied = True
                            new[item] = val
                    elif item != val:
                        return None
        return new if copied else dict(env)

    def instantiate_id(self, env: Mapping) -> object:
        """The ^id value of this pattern under env (a tuple for ^id (?r ?o))."""
        return instantiate(self.id_vars, env)


_constant = ast.constant_value


def instantiate(value: ast.Value | None, env: Mapping) -> object:
    if value is None:
        return None
    if isinstance(value, ast.Tuple):
        return tuple(instantiate(i, env) for i in value.items)
    if isinstance(value, ast.Var):
        return env.get(value.name)
    return _constant(value)


def match_elements(patterns: tuple[CPattern, ...], percepts: Percepts, env: dict) -> Iterator[dict]:
    """All bindings of the patterns to distinct percepts, extending env."""
    if not patterns:
        yield env
        return
    first, rest = patterns[0], patterns[1:]
    for attrs in percepts.get(first.type, ()):
        new = first.match(attrs, env)
        if new is not None:
            yield from match_elements(rest, percepts, new)


class CCondition:
    """A condition compiled: a belief pattern (or percept pattern), maybe negated."""

    __slots__ = ("pattern", "negated", "is_concept", "condition")

    def __init__(self, condition: ast.Condition, concept_names: set[str]) -> None:
        self.condition = condition
        self.negated = isinstance(condition, ast.Not)
        pattern = condition.pattern if self.negated else condition
        self.pattern = CPattern(pattern)
        self.is_concept = pattern.type in concept_names


def match_conditions(
    conds: tuple[CCondition, ...], state: BeliefState, env: dict, veracity: float = 1.0
) -> Iterator[tuple[dict, float]]:
    """Bindings that satisfy the conditions, with the conjunction's veracity."""
    if not conds:
        yield env, veracity
        return
    first, rest = conds[0], conds[1:]
    if not first.is_concept:  # a condition on percepts (as motives in Table 1 (d) use)
        rows = state.percepts.get(first.pattern.type, ())
        if first.negated:  # (not P): no percept matches
            if not any(first.pattern.match(attrs, env) is not None for attrs in rows):
                yield from match_conditions(rest, state, env, veracity)
            return
        for attrs in rows:
            new = first.pattern.match(attrs, env)
            if new is not None:
                yield from match_conditions(rest, state, new, veracity)
        return
    table = state.beliefs.get(first.pattern.type, {})
    ident = first.pattern.instantiate_id(env)
    if ident is not None and _ground(ident):
        candidates = [table[ident]] if ident in table else []
    else:
        candidates = list(table.values())
    if first.negated:
        # (not C): 1 - V(C) for the matching belief, 1 when there is none
        v = 1.0
        for b in candidates:
            if first.pattern.match(b.slots, env) is not None:
                v = min(v, 1.0 - b.veracity)
        yield from match_conditions(rest, state, env, min(veracity, v))
        return
    for b in candidates:
        new = first.pattern.match(b.slots, env)
        if new is not None:
            yield from match_conditions(rest, state, new, min(veracity, b.veracity))


def _bind_id(value: ast.Value | None, ident: object, env: dict) -> bool:
    """Match a head's ^id (a variable, a constant or a tuple of them) to an ^id value,
    binding its variables in env; False when no belief with that head has it."""
    if value is None:
        return True
    if isinstance(value, ast.Var):
        if value.name in env:
            return env[value.name] == ident
        env[value.name] = ident
        return True
    if isinstance(value, ast.Tuple):
        if not isinstance(ident, tuple) or len(ident) != len(value.items):
            return False
        return all(_bind_id(item, part, env) for item, part in zip(value.items, ident, strict=True))
    return _constant(value) == ident


def _ground(ident: object) -> bool:
    if isinstance(ident, tuple):
        return all(i is not None for i in ident)
    return ident is not None


# ---------------------------------------------------------------- compiled concepts


def clamp01(v: float) -> float:
    return 0.0 if v < 0.0 else (1.0 if v > 1.0 else float(v))


class CConcept:
    def __init__(self, concept: ast.Concept, library: FunctionLibrary, concept_names: set[str]) -> None:
        self.concept = concept
        self.name = concept.name
        self.elements = tuple(CPattern(p) for p in concept.elements)
        self.conditions = tuple(CCondition(c, concept_names) for c in concept.conditions)
        self.binds = tuple((b.var, compile_expr(b.expr, library)) for b in concept.binds)
        self.veracity: Compiled | None = compile_expr(concept.veracity, library) if concept.veracity else None
        self.head = CPattern(concept.head)
        self.head_slots = tuple((s.attr, s.value) for s in concept.head.slots)
        self.depends = {c.pattern.type for c in self.conditions if c.is_concept}

    def infer_generic(self, state: BeliefState, table: dict) -> None:
        for env in match_elements(self.elements, state.percepts, {}):
            for env2, v_conds in match_conditions(self.conditions, state, env):
                env3 = bind_all(self.binds, env2)
                v = v_conds
                if self.veracity is not None:
                    own = self.veracity(env3)
                    v = min(v, clamp01(_number(own, self.concept.veracity)))
                slots = {attr: instantiate(value, env3) for attr, value in self.head_slots}
                ident = slots.get("id")
                old = table.get(ident)
                if old is None or v > old.veracity:
                    table[ident] = Belief(self.name, ident, slots, v)


def bind_all(binds, env: dict) -> dict:
    if not binds:
        return env
    env = dict(env)
    for var, fn in binds:
        env[var] = fn(env)
    return env


def _number(value: object, expr: ast.Expr, what: str = "veracity") -> float:
    if isinstance(value, bool):
        return 1.0 if value else 0.0
    if not isinstance(value, (int, float)):
        raise PugError(expr.span, f"{what} must be a number, got {value!r}")
    return float(value)


class CMotive:
    def __init__(self, motive: ast.Motive, library: FunctionLibrary, concept_names: set[str]) -> None:
        self.motive = motive
        self.head = CPattern(motive.head)
        self.elements = tuple(CPattern(p) for p in motive.elements)
        self.conditions = tuple(CCondition(c, concept_names) for c in motive.conditions)
        self.binds = tuple((b.var, compile_expr(b.expr, library)) for b in motive.binds)
        self.function = compile_expr(motive.function, library)

    def apply(self, state: BeliefState) -> None:
        """Add this motive's utilities to the beliefs it applies to."""
        for belief, utility in list(self.utilities(state)):
            belief.utility += utility

    def utilities(self, state: BeliefState) -> Iterator[tuple[Belief, float]]:
        """(belief, utility) for each belief this motive applies to; utility is the
        motive's function scaled by the belief's veracity."""
        for belief in state.beliefs.get(self.head.type, {}).values():
            if belief.veracity <= 0.0:
                continue
            env = self.head.match(belief.slots, {})
            if env is None:
                continue
            for env1 in match_elements(self.elements, state.percepts, env):
                for env2, v in match_conditions(self.conditions, state, env1):
                    env3 = bind_all(self.binds, env2)
                    value = _number(self.function(env3), self.motive.function, "a motive's utility")
                    yield belief, value * belief.veracity * v
                    break
                else:
                    continue
                break


def _same_objects(a: list, b: list) -> bool:
    return len(a) == len(b) and all(x is y for x, y in zip(a, b, strict=True))


def concept_order(kb: KnowledgeBase) -> list[ast.Concept]:
    """Concepts with each after those its :conditions refer to (cycles: checker's job)."""
    order: list[ast.Concept] = []
    seen: set[str] = set()

    def visit(name: str, stack: tuple[str, ...]) -> None:
        if name in seen or name in stack or name not in kb.concepts:
            return
        concept = kb.concepts[name]
        for c in concept.conditions:
            p = c.pattern if isinstance(c, ast.Not) else c
            visit(p.type, (*stack, name))
        seen.add(name)
        order.append(concept)

    for name in kb.concepts:
        visit(name, ())
    return order


LAYERS_KEPT = 64  # specialised layers kept per kb (layouts a world alternates, simulation's subsets)
CODES_KEPT = 4096  # concepts' compiled code kept per kb (concept x restriction x part of a layout)


class Inference:
    """The compiled belief layer of a knowledge base.

    `infer` runs code specialised to the percepts' layout (`pug.joins.Layer`: the kb's
    concepts, motives and processes unrolled over the known entities), built the first
    time a layout is seen and kept; `infer_reference` is the generic matcher, the
    reference that the specialised code must agree with (tests/test_specialise.py)."""

    def __init__(self, kb: KnowledgeBase, previous: Inference | None = None) -> None:
        """`previous`: the Inference of this kb before it grew; its code for subsets of
        concepts that did not change is kept (see `_inherit`)."""
        self.kb = kb
        self.version = kb.version
        self.library = FunctionLibrary(kb.functions, previous.library if previous is not None else None)
        names = set(kb.concepts)
        self.concepts = [CConcept(c, self.library, names) for c in concept_order(kb)]
        self.by_name = {c.name: c for c in self.concepts}
        self.motives = [CMotive(m, self.library, names) for m in kb.motives]
        self._valuing: dict[str, set[str]] = {}  # concept -> what its motives' conditions read
        for m in self.motives:
            self._valuing.setdefault(m.head.type, set()).update(c.pattern.type for c in m.conditions)
        # attributes the agent's own controls and processes change: read at run time;
        # every other attribute is part of the layout (checked, and folded into the code)
        self.dynamic = frozenset(kb.control_attrs()) | {
            slot.attr for p in kb.processes.values() for c in p.changes for slot in c.slots if slot.attr != "id"
        }
        self._controls = frozenset(kb.control_attrs())
        self._layers: dict[tuple, Layer] = {}
        self._last: dict[tuple, Layer] = {}  # the last layer used, per (subset, restriction)
        self._closures: dict[frozenset[str], frozenset[str]] = {}
        self._utilities: dict = {}  # motive -> compiled utility function, shared by layers
        # (concept name or (name, ids), the part of a layout its elements read) -> its
        # ConceptCode: layouts that differ only in entities a concept does not match
        # (the rover's edges coming into view) share its code
        self._codes: dict[tuple, object] = {}
        # layout -> the first layer built for it, whose process code (predict, advance)
        # every later layer of the layout shares: it depends on the processes only
        self._process_code: dict[tuple, Layer] = {}
        self.layers_built = 0
        if previous is not None:
            self._inherit(previous)

    def _inherit(self, previous: Inference) -> None:
        """Keep the previous Inference's layers for subsets of concepts (mental
        simulation's) that mean the same here: the same concept forms, the same names
        being concepts in their conditions, the same motives, processes, functions and
        dynamic attributes. Learning adds forms, so most of a search's subsets carry
        over; the full layer, which holds the new concepts, does not."""
        kb, old = self.kb, previous.kb
        if (
            self.dynamic - previous.dynamic
            or not _same_objects(kb.motives, old.motives)
            or not _same_objects(list(kb.processes.values()), list(old.processes.values()))
            or self.library.kept != set(previous.library.compiled)
        ):
            return
        self.dynamic = previous.dynamic  # attributes promoted there are dynamic here too
        added = set(kb.concepts) - set(old.concepts)

        def same(n: str) -> bool:
            return kb.concepts.get(n) is old.concepts[n] and not any(
                scope.condition_pattern(c).type in added for c in old.concepts[n].conditions
            )

        for (only, restrict, layout), layer in previous._layers.items():
            if only is None or layout[0] != self.dynamic:
                continue
            if all(same(n) for n in only):
                layer.owner = self
                self._layers[(only, restrict, layout)] = layer
        self._codes = {  # each concept's code, likewise
            k: code for k, code in previous._codes.items() if k[1][0] == self.dynamic and same(code.concept.name)
        }
        # process code reads the concepts the processes' conditions name, none of them new
        read = {scope.condition_pattern(c).type for p in kb.processes.values() for c in p.conditions}
        if not read & added:
            self._process_code = {k: v for k, v in previous._process_code.items() if k[0] == self.dynamic}

    # ------------------------------------------------------------ specialised
    def infer(self, percepts: Percepts, only: frozenset[str] | None = None, restrict=None) -> BeliefState:
        """Beliefs from percepts; with `only`, just those concepts and what they need
        (mental simulation infers only what its judgement reads); with `restrict`
        (a frozenset of (concept, frozenset of ^id values), concepts of `only`),
        those concepts only at those ^id values (a simulated intention reads its
        conditions at its own ids; nothing else may read them)."""
        if only is not None:
            only = self._closed(only)
        layer = self._last.get((only, restrict))
        beliefs = self._run(layer, percepts) if layer is not None else None
        if beliefs is None:
            layer = self.layer_for(percepts, only, restrict)
            beliefs = self._run(layer, percepts)
            if beliefs is None:
                raise GeneratedCodeError("specialised code rejects the layout it was built for")
        return BeliefState(percepts, beliefs, layer)

    def complete(self, state: BeliefState) -> BeliefState:
        """Fill in, in place, the concepts a demand-driven inference (`infer(P, only)`)
        left out of `state`, for a reader that may look at any concept (the learner,
        the detour's choice, a record's beliefs). The tables already there are kept as
        they are (each was inferred from the same percepts and inputs, so the full
        layer's would be equal); the order becomes the full inference's."""
        layer = state.layer
        if layer is None or layer.only is None:
            return state
        full = self.infer(state.percepts)
        beliefs = state.beliefs
        partial = {name for name, _ids in layer.restrict or ()}
        ordered = {name: table if name in partial else beliefs.get(name, table) for name, table in full.beliefs.items()}
        ordered.update((name, table) for name, table in beliefs.items() if name not in ordered)
        beliefs.clear()
        beliefs.update(ordered)
        return state

    @property
    def last_layer(self) -> Layer | None:
        return self._last.get((None, None))

    def _closed(self, only: frozenset[str]) -> frozenset[str]:
        closed = self._closures.get(only)
        if closed is None:
            closed = self._closures[only] = frozenset(self.needed_for(set(only)))
        return closed

    def _run(self, layer: Layer, percepts: Percepts):
        try:
            return layer.infer(percepts)
        except Exception as exc:
            # a user's fault (division by zero, a symbol where a number goes): the
            # reference path raises it with the expression's position and bindings
            self.infer_reference(percepts)
            raise GeneratedCodeError(f"specialised inference failed where the reference did not: {exc!r}") from exc

    def layer_for(self, percepts: Percepts, only: frozenset[str] | None = None, restrict=None) -> Layer:
        """The specialised code for this layout of percepts (and, with `only`, this
        closed set of concepts; with `restrict`, some of them at some ids), built when
        first needed."""
        key = (only, restrict, self._layout_key(percepts))
        layer = self._layers.get(key)
        if layer is None:
            last = next(iter(self._last.values()), None)
            if last is not None:
                self._promote(last.percepts, percepts)
                key = (only, restrict, self._layout_key(percepts))
            concepts = [c.concept for c in self.concepts if only is None or c.name in only]
            motives = [m for m in self.kb.motives if only is None or m.head.type in only]
            shared = self._process_code.get(key[2])  # every layer of a layout shares it
            layer = Layer(
                concepts,
                motives,
                self.library,
                percepts,
                self.dynamic,
                Belief,
                set(self.kb.concepts),
                utilities=self._utilities,
                processes=list(self.kb.processes.values()),
                predict=shared,
                codes=self._codes_kept(),
                layout=key[2],
                control_attrs=self._controls,
                restrict=dict(restrict) if restrict else None,
            )
            layer.owner = self
            layer.only = only
            layer.restrict = restrict
            self.layers_built += 1
            if shared is None:
                if len(self._process_code) >= LAYERS_KEPT:
                    self._process_code.pop(next(iter(self._process_code)))
                self._process_code[key[2]] = layer
            if len(self._layers) >= LAYERS_KEPT:
                self._layers.pop(next(iter(self._layers)))
            self._layers[key] = layer
        self._last[(only, restrict)] = layer
        return layer

    def _codes_kept(self) -> dict:
        """The concepts' compiled code, shared by every layer of every layout (keyed by
        the part of the layout each reads); the oldest go first past CODES_KEPT."""
        while len(self._codes) > CODES_KEPT:
            self._codes.pop(next(iter(self._codes)))
        return self._codes

    def _layout_key(self, percepts: Percepts) -> tuple:
        return layout_key(percepts, self.dynamic)

    def _promote(self, before: Percepts, now: Percepts) -> None:
        """Attributes that changed between two layouts of the same entities are
        dynamic from now on (a world may change what the kb's processes do not)."""
        changed = set()
        for t, rows in now.items():
            old = before.get(t, ())
            if len(old) != len(rows):
                return
            for a_row, b_row in zip(old, rows, strict=True):
                if a_row.get("id") != b_row.get("id"):
                    return
                changed |= {a for a, v in b_row.items() if a not in self.dynamic and a_row.get(a, v) != v}
        if changed:
            self.dynamic = self.dynamic | changed

    # ------------------------------------------------------------ reference
    def infer_reference(self, percepts: Percepts, only: set[str] | None = None) -> BeliefState:
        """The generic matcher: each concept in order, then each motive (with `only`,
        just those concepts and what they need, as `infer`)."""
        if only is not None:
            only = self.needed_for(set(only))
        state = BeliefState(percepts)
        for concept in self.concepts:
            if only is None or concept.name in only:
                concept.infer_generic(state, state.beliefs.setdefault(concept.name, {}))
        for motive in self.motives:
            motive.apply(state)
        return state

    def read_at(self, whole: set[str], at: dict[str, set]) -> tuple[frozenset[str], frozenset | None]:
        """What a reader of some concepts needs inferred: those in `whole` at every id,
        those in `at` (concept -> ^id values) at those ids only. Returns the set closed
        under dependencies (`needed_for`) and the (concept, ids) pairs of the concepts
        needed at some ids only (None: none), for `infer(P, only, restrict)`. A concept
        read at some ids reads each condition at the ids its head's ^id binds the
        condition's to there; a condition whose ^id the head's does not fix, or that a
        concept needed whole (or a motive valuing one) reads, is needed whole."""
        closed = self.needed_for(set(whole) | set(at))
        whole = set(whole) | {d for n in closed for d in self._valuing.get(n, ())}
        at = {n: set(ids) for n, ids in at.items()}
        for c in reversed(self.concepts):  # dependency order reversed: readers first
            if c.name not in closed:
                continue
            ids = None if c.name in whole else at.get(c.name)
            for cond in c.conditions:
                t = cond.pattern.type
                if not cond.is_concept or t in whole:
                    continue
                if ids is None:
                    whole.add(t)
                    continue
                wanted = at.setdefault(t, set())
                for ident in ids:
                    env: dict = {}
                    if not _bind_id(c.head.id_vars, ident, env):
                        continue  # no belief of c has this id
                    read = cond.pattern.instantiate_id(env)
                    if not _ground(read):
                        whole.add(t)
                        break
                    wanted.add(read)
        restrict = frozenset((n, frozenset(ids)) for n, ids in at.items() if n in closed and n not in whole)
        return frozenset(closed), restrict or None

    def needed_for(self, names: set[str]) -> set[str]:
        """The concepts that `names` depend on, transitively, with themselves: each
        concept's conditions, and the conditions of the motives valuing it (its
        utility reads them)."""
        out: set[str] = set()
        todo = [n for n in names if n in self.by_name]
        while todo:
            n = todo.pop()
            if n in out:
                continue
            out.add(n)
            todo.extend(d for d in self.by_name[n].depends if d in self.by_name)
            todo.extend(d for d in self._valuing.get(n, ()) if d in self.by_name)
        return out
