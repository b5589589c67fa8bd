"""Concepts, motives and processes compiled into single Python functions.

The generic matcher in pug.beliefs walks patterns with dictionaries and generators;
this module generates, once per structure, nested loops over the percepts of each
element's type, with attribute tests, belief look-ups for conditions, the binds and
the veracity as straight-line code over local variables. Like pug.expr, the source is
built only from our own templates over the validated AST. When generated code faults,
the caller reruns the generic path, which reports the exact expression and bindings.
"""

from __future__ import annotations

import math
import re

from pug.expr import FunctionLibrary, _build, _Gen, float_typed
from pug.syntax import ast

_MISS = object()


def _one(table, key):
    """A 0- or 1-tuple: lets a single look-up sit where a loop is (so `continue` works)."""
    if table is None:
        return ()
    b = table.get(key)
    return (b,) if b is not None else ()


def _all(table):
    return tuple(table.values()) if table else ()


class _Scope:
    def __init__(self) -> None:
        self.names: dict[str, str] = {}

    def bound(self, var: str) -> bool:
        return var in self.names

    def bind(self, var: str) -> str:
        if var not in self.names:
            self.names[var] = f"v{len(self.names)}"
        return self.names[var]


class JoinCompiler:
    """Emit the nested-loop code for one structure."""

    belief_cls = None  # set where beliefs of veracity 0 may be made once (`belief`)

    def __init__(self, library: FunctionLibrary, concept_names: set[str]) -> None:
        self.library = library
        self.concept_names = concept_names
        self.lines: list[str] = []
        self.scope = _Scope()
        self.gen = _Gen(library)
        self.depth = 1
        self.counter = 0
        self.first_only = False  # processes: stop at the first condition match (a `hit` flag)
        self.idents: list[str] | None = None  # when a list: each concept block's ^id code

    # ------------------------------------------------------------ emit helpers
    def emit(self, line: str) -> None:
        self.lines.append("    " * self.depth + line)

    def const(self, value: object) -> str:
        return self.gen.const(value)

    def expr(self, e: ast.Expr) -> str:
        self.gen.params = dict(self.scope.names)
        return self.gen.gen(e)

    def table_code(self, predicate: str) -> str:
        """Python for a concept's belief table (id -> Belief), or None when it has none."""
        return f"B.get({self.const(predicate)})"

    def loop(self, header: str, *, over_elements: bool = False) -> None:
        """Open a loop. With first_only (a process's :conditions), a condition loop stops
        once a condition matched; an element loop starts each match afresh."""
        self.emit(header)
        self.depth += 1
        if self.first_only:
            self.emit("hit = False" if over_elements else "if hit: break")

    def fresh(self, base: str) -> str:
        self.counter += 1
        return f"{base}{self.counter}"

    # ------------------------------------------------------------ patterns
    def tests(self, pattern: ast.Pattern, src: str, scope: _Scope, slots_of: str = "") -> None:
        """Attribute tests of a pattern against dict `src` (continue on mismatch)."""
        for slot in pattern.slots:
            getter = f"{src}.get({self.const(slot.attr)}, _MISS)"
            v = slot.value
            if isinstance(v, ast.Var):
                if scope.bound(v.name):
                    self.emit(f"if {getter} != {scope.names[v.name]}: continue")
                else:
                    name = scope.bind(v.name)
                    self.emit(f"{name} = {getter}")
                    self.emit(f"if {name} is _MISS: continue")
            elif isinstance(v, ast.Tuple):
                t = self.fresh("t")
                self.emit(f"{t} = {getter}")
                self.emit(f"if {t} is _MISS: continue")
                self.emit(f"if {t}.__class__ is not tuple: {t} = ({t},)")
                self.emit(f"if len({t}) != {len(v.items)}: continue")
                for k, item in enumerate(v.items):
                    if isinstance(item, ast.Var):
                        if scope.bound(item.name):
                            self.emit(f"if {t}[{k}] != {scope.names[item.name]}: continue")
                        else:
                            self.emit(f"{scope.bind(item.name)} = {t}[{k}]")
                    else:
                        self.emit(f"if {t}[{k}] != {self.const(_constant(item))}: continue")
            else:
                self.emit(f"if {getter} != {self.const(_constant(v))}: continue")

    def element(self, pattern: ast.Pattern) -> None:
        e = self.fresh("e")
        self.loop(f"for {e} in P.get({self.const(pattern.type)}, ()):", over_elements=True)
        self.tests(pattern, e, self.scope)

    def id_code(self, value: ast.Value | None, scope: _Scope) -> str | None:
        """Python for a pattern's ^id when all of it is bound here, else None."""
        if value is None:
            return None
        if isinstance(value, ast.Tuple):
            parts = []
            for item in value.items:
                if isinstance(item, ast.Var):
                    if not scope.bound(item.name):
                        return None
                    parts.append(scope.names[item.name])
                else:
                    parts.append(self.const(_constant(item)))
            return "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"
        if isinstance(value, ast.Var):
            return scope.names.get(value.name)
        return self.const(_constant(value))

    def condition(self, cond: ast.Condition, ver: str) -> str:
        """Emit the matching of one condition; returns the name holding the
        conjunction so far (a fresh name per level: loops must not leak minima)."""
        negated = isinstance(cond, ast.Not)
        out = self.fresh("c")
        pattern = cond.pattern if negated else cond
        if pattern.type not in self.concept_names:  # a percept pattern (as in Table 1 (d))
            if negated:
                found = self.fresh("f")
                self.emit(f"{found} = False")
                e = self.fresh("e")
                self.emit(f"for {e} in P.get({self.const(pattern.type)}, ()):")
                self.depth += 1
                inner = _Scope()
                inner.names = dict(self.scope.names)
                self.tests(pattern, e, inner)
                self.emit(f"{found} = True")
                self.emit("break")
                self.depth -= 1
                self.emit(f"if {found}: continue")
            else:
                JoinCompiler.element(self, pattern)  # a percept condition: always a loop
            self.emit(f"{out} = {ver}")
            return out
        table = self.table_code(pattern.type)
        ident = self.id_code(pattern.get("id"), self.scope)
        source = f"_one({table}, {ident})" if ident is not None else f"_all({table})"
        b = self.fresh("b")
        if negated:
            nv = self.fresh("n")
            self.emit(f"{nv} = 1.0")
            self.emit(f"for {b} in {source}:")
            self.depth += 1
            inner = _Scope()
            inner.names = dict(self.scope.names)
            self.tests(pattern, f"{b}.slots", inner)
            self.emit(f"if 1.0 - {b}.veracity < {nv}: {nv} = 1.0 - {b}.veracity")
            self.depth -= 1
            self.emit(f"{out} = {nv} if {nv} < {ver} else {ver}")
            return out
        self.loop(f"for {b} in {source}:")
        self.tests(pattern, f"{b}.slots", self.scope)
        self.emit(f"{out} = {b}.veracity if {b}.veracity < {ver} else {ver}")
        return out

    def binds(self, binds: tuple[ast.Bind, ...]) -> None:
        for b in binds:
            code = self.expr(b.expr)
            self.emit(f"{self.scope.bind(b.var)} = {code}")

    def match(self, form, head_tests: tuple[ast.Pattern, str] | None = None) -> str:
        """The shared opening of every structure: a one-pass loop (so `continue` always
        has a loop), optional tests on a head belief, the element loops, the condition
        look-ups and the binds. Returns the name holding the conditions' conjunction."""
        self.emit("for _once in (0,):")
        self.depth += 1
        if head_tests is not None:
            self.tests(head_tests[0], head_tests[1], self.scope)
        for p in form.elements:
            self.element(p)
        self.emit("ver = 1.0")
        ver = "ver"
        for c in form.conditions:
            ver = self.condition(c, ver)
        # the binds and what follows them run straight through, once per match: they
        # share common sub-expressions (closed when the structure ends)
        self.region_at = len(self.lines)
        self.gen.open_region(_straight_line(form))
        self.binds(form.binds)
        return ver

    def head(self, concept: ast.Concept, ver: str, table: str) -> None:
        """The belief a concept match yields: its veracity (own expression and the
        conditions' conjunction), its head slots, kept when it beats an earlier one."""
        if concept.veracity is not None:
            code = self.expr(concept.veracity)
            code = code if float_typed(concept.veracity) else f"_num({code})"
            if concept.conditions:
                self.emit(f"own = {code}")
                self.emit("own = 0.0 if own < 0.0 else (1.0 if own > 1.0 else own)")
                self.emit(f"v = own if own < {ver} else {ver}")
            else:
                self.emit(f"v = {code}")
                self.emit("v = 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)")
        else:
            self.emit(f"v = {ver}")
        slots = []
        ident = "None"
        for slot in concept.head.slots:
            if isinstance(slot.value, ast.Tuple):
                code = self.id_code(slot.value, self.scope)
            elif isinstance(slot.value, ast.Var):
                code = self.scope.names.get(slot.value.name, "None")
            else:
                code = self.const(_constant(slot.value))
            if slot.attr == "id":  # the last ^id is the one the slots dict keeps
                ident = code or "None"
            slots.append((self.const(slot.attr), slot.attr == "id", code or "None"))
        self.emit(f"ident = {ident}")
        if self.idents is not None:
            self.idents.append(ident)
        self.emit(f"old = {table}.get(ident)")
        name = self.const(concept.name)
        self.emit(f"if old is None or v > old.veracity: {table}[ident] = {self.belief(name, ident, slots)}")

    def belief(self, name: str, ident: str, slots: list[tuple[str, bool, str]]) -> str:
        """The expression making a block's belief of veracity v. With `belief_cls` set
        (a layout's concept code), a block whose ^id and slots are all known now makes
        its belief of veracity +0.0 once, here, and every table of the layout holds
        that one object: most beliefs a simulated state infers are about entities far
        from anything (an obstacle behind the robot is in no cone), and making them was
        most of what inferring them cost. Nothing changes a belief of veracity 0 (a
        motive adds utility only above 0, in `Layer` and `CMotive.apply`; readers only
        read); -0.0, or a value of another type, is made as before."""
        made = "{" + ", ".join(f"{k}: {'ident' if is_id else code}" for k, is_id, code in slots) + "}"
        make = f"_Belief({name}, ident, {made}, v)"
        consts = self.gen.consts
        if self.belief_cls is None or ident not in consts or not all(is_id or c in consts for _k, is_id, c in slots):
            return make
        key = consts[ident]
        values = {consts[k]: key if is_id else consts[c] for k, is_id, c in slots}
        zero = self.const(self.belief_cls(consts[name], key, values, 0.0))
        return f"{zero} if v == 0.0 and v.__class__ is _float and _copysign(1.0, v) > 0.0 else {make}"

    def changes(self, process: ast.Process, ver: str | None = None) -> None:
        """A process match's increments, added into `out` keyed (id, attribute), each
        weighed by `ver`, its conditions' conjunction (as `state.CProcess.increments`)."""
        for change in process.changes:
            ident = self.id_code(change.get("id"), self.scope) or "None"
            for slot in change.slots:
                if slot.attr == "id":
                    continue
                k = self.key_code(change.get("id"), ident, slot.attr)
                weight = f" * {ver}" if ver is not None else ""
                self.emit(f"out[{k}] = out.get({k}, 0.0) + ({self.expr(slot.value)}){weight}")

    def key_code(self, _value, ident: str, attr: str) -> str:
        """A local holding the (id, attribute) key of one increment."""
        k = self.fresh("k")
        self.emit(f"{k} = ({ident}, {self.const(attr)})")
        return k

    def build(self, name: str, params: str, consts: dict) -> object:
        source = f"def {name}({params}):\n" + "\n".join(self.lines) + "\n"
        return _build(source, {**self.gen.consts, **consts}, name)


_constant = ast.constant_value


def scope_type(condition) -> str:
    """The type a condition's pattern names (negated or not)."""
    return (condition.pattern if isinstance(condition, ast.Not) else condition).type


def _num(v):
    if v.__class__ is float:
        return v
    if v.__class__ is bool:
        return 1.0 if v else 0.0
    if v.__class__ is int:
        return float(v)
    raise TypeError("not a number")


_RUNTIME = {
    "_MISS": _MISS,
    "_one": _one,
    "_all": _all,
    "_num": _num,
    "tuple": tuple,
    "len": len,
    "_float": float,
    "_copysign": math.copysign,
}


def compile_motive(motive: ast.Motive, library: FunctionLibrary, concept_names: set[str]):
    """fn(P, B, hb) -> this motive's utility for head belief hb (None if it does not apply)."""
    jc = JoinCompiler(library, concept_names)
    ver = jc.match(motive, (motive.head, "hb.slots"))
    code = jc.expr(motive.function)
    jc.emit(f"return {code if float_typed(motive.function) else f'_num({code})'} * hb.veracity * {ver}")
    jc.gen.close_region()
    jc.depth = 1
    jc.emit("return None")
    return jc.build("_utility", "P, B, hb", _RUNTIME)


# ---------------------------------------------------------------- specialised to a layout


def _straight_line(form) -> list[ast.Expr]:
    """The expressions a structure evaluates after its matching, in order: binds, then
    a concept's veracity, a motive's function or a process's changes."""
    exprs = [b.expr for b in form.binds]
    for e in (getattr(form, "veracity", None), getattr(form, "function", None)):
        if e is not None:
            exprs.append(e)
    exprs += [slot.value for p in getattr(form, "changes", ()) for slot in p.slots if slot.attr != "id"]
    return exprs


class GeneratedCodeError(RuntimeError):
    """Generated code failed where the reference matcher did not: a bug in pug."""


# The most entity combinations one structure is unrolled over, a block each. Source and
# compile time grow with them, and a structure over three entities grows as the cube of
# their number: gap-blocked over 100 obstacles would be 10^6 blocks, more memory than
# this machine has, where the loops it is compiled with instead are one block. The
# bundled families stay below it (a corridor's 17 posts, 17^3 = 4,913 triples).
UNROLL_LIMIT = 10_000


class _Unsupported(Exception):
    """A pattern the layout compiler does not unroll (it is compiled with loops)."""


class LayerCompiler(JoinCompiler):
    """Every concept, motive and process of a knowledge base, unrolled over one layout
    of percepts: each element pattern is matched *now* against the known entities on
    its static attributes (ids, types, radii: those no control or process changes), so
    the code holds one straight-line block per entity combination that can match,
    reading the dynamic attributes (distance, angle, controls) from locals filled by a
    prologue. The prologue checks that the percepts still have this layout and makes
    the function return None when they do not (the caller then builds another)."""

    def __init__(self, library: FunctionLibrary, concept_names: set[str], percepts, dynamic: frozenset) -> None:
        super().__init__(library, concept_names)
        self.percepts = percepts
        self.dynamic = dynamic
        self.static: dict[str, object] = {}  # variables bound to a value known now
        self.combo: tuple | None = None  # rows chosen for the element patterns being emitted
        self.mentioned: dict[str, set[str]] = {}  # type -> attributes element patterns name
        self.reads: dict[tuple, str] = {}  # (type, row, attr) -> local holding it
        self.tables: dict[str, str] = {}
        self.allowed: frozenset | None = None  # the only ^id values to emit blocks for
        self.head_id: ast.Value | None = None  # the ^id of the structure those are of

    # ------------------------------------------------------------ values known now
    def lit(self, value: object) -> str:
        """A value read from the entities now: a named constant, so the same
        structures over entities of the same shape give the same source (and Python
        compiles it once, pug.expr._build)."""
        return self.const(value)

    def table_code(self, predicate: str) -> str:
        return self.tables.get(predicate, "None")

    def read(self, etype: str, row: int, attr: str) -> str:
        key = (etype, row, attr)
        if key not in self.reads:
            self.reads[key] = f"x{len(self.reads)}"
        return self.reads[key]

    def known_value(self, value: ast.Value | None, scope: _Scope) -> tuple[bool, object]:
        """(True, the value) when a pattern value is known now, else (False, None)."""
        if value is None:
            return False, None
        if isinstance(value, ast.Tuple):
            parts = [self.known_value(i, scope) for i in value.items]
            return all(k for k, _ in parts), tuple(v for _, v in parts)
        if isinstance(value, ast.Var):
            known = value.name in self.static and value.name in scope.names
            return known, self.static.get(value.name) if known else None
        return True, _constant(value)

    def id_code(self, value, scope):
        known, ident = self.known_value(value, scope)
        if known and isinstance(value, ast.Tuple):
            return self.const(ident)
        return super().id_code(value, scope)

    def key_code(self, value, ident: str, attr: str) -> str:
        known, v = self.known_value(value, self.scope)
        return self.const((v, attr)) if known else super().key_code(value, ident, attr)

    def condition(self, cond: ast.Condition, ver: str) -> str:
        """A condition on a belief whose ^id is known now, and that tests nothing
        else, is one look-up (the table is keyed by ^id); others as JoinCompiler."""
        negated = isinstance(cond, ast.Not)
        pattern = cond.pattern if negated else cond
        known, _ = self.known_value(pattern.get("id"), self.scope)
        if pattern.type not in self.concept_names or not known or len(pattern.slots) != 1:
            return super().condition(cond, ver)
        b, out = self.fresh("b"), self.fresh("c")
        self.emit(f"{b} = {self.table_code(pattern.type)}")
        self.emit(f"{b} = {b}.get({self.id_code(pattern.get('id'), self.scope)}) if {b} is not None else None")
        if negated:
            n = self.fresh("n")
            self.emit(f"{n} = 1.0 - {b}.veracity if {b} is not None else 1.0")
            self.emit(f"{out} = {n} if {n} < {ver} else {ver}")
        else:
            self.emit(f"if {b} is None: continue")
            self.emit(f"{out} = {b}.veracity if {b}.veracity < {ver} else {ver}")
        return out

    def binds(self, binds: tuple[ast.Bind, ...]) -> None:
        for b in binds:  # a fresh local: names may be literals or prologue reads
            code = self.expr(b.expr)
            name = self.fresh("w")
            self.scope.names[b.var] = name
            self.static.pop(b.var, None)
            self.emit(f"{name} = {code}")

    # ------------------------------------------------------------ element patterns
    def slot(self, slot: ast.Slot, etype: str, j: int, names: dict, static: dict, emit: bool) -> bool:
        """Match one slot against row j of etype: False when it cannot match (known
        now); emits the tests that only the run can decide."""
        row = self.percepts[etype][j]
        attr, v = slot.attr, slot.value
        self.mentioned.setdefault(etype, set()).add(attr)
        if attr not in row:
            return False
        if attr in self.dynamic:
            if isinstance(v, ast.Tuple):
                raise _Unsupported
            code = self.read(etype, j, attr) if emit else "?"
            if isinstance(v, ast.Var):
                if v.name not in names:
                    names[v.name] = code
                    static.pop(v.name, None)
                elif emit:
                    self.emit(f"if {code} != {names[v.name]}: continue")
            elif emit:
                self.emit(f"if {code} != {self.const(_constant(v))}: continue")
            return True
        value = row[attr]
        if isinstance(v, ast.Var):
            return self.known(v.name, value, names, static, emit)
        if isinstance(v, ast.Tuple):
            values = value if isinstance(value, tuple) else (value,)
            if len(values) != len(v.items):
                return False
            for item, val in zip(v.items, values, strict=True):
                if isinstance(item, ast.Var):
                    if not self.known(item.name, val, names, static, emit):
                        return False
                elif val != _constant(item):
                    return False
            return True
        return not (value != _constant(v))

    def known(self, var: str, value: object, names: dict, static: dict, emit: bool) -> bool:
        """A variable meets a value known now: bind it, compare it, or emit the test."""
        if var not in names:
            names[var] = self.lit(value) if emit else "?"
            static[var] = value
            return True
        if var in static:
            return not (static[var] != value)
        if emit:
            self.emit(f"if {names[var]} != {self.lit(value)}: continue")
        return True

    def combos(self, patterns: tuple[ast.Pattern, ...]) -> list[tuple[int, ...]]:
        """Row choices (one per element pattern) that the static attributes allow; more
        than UNROLL_LIMIT of them are compiled with loops instead (_Unsupported)."""
        out: list[tuple[int, ...]] = []
        for p in patterns:  # the prologue checks all of them, matched or not
            self.mentioned.setdefault(p.type, set()).update(s.attr for s in p.slots)

        def walk(k: int, names: dict, static: dict, chosen: tuple) -> None:
            # a restricted structure drops a combination as soon as its ^id is fixed
            # and not allowed (gap-blocked at (A B *): 17 rows walked for ?c, not 17^3)
            if self.allowed is not None and not _static_id(self.head_id, static, self.allowed):
                return
            if k == len(patterns):
                out.append(chosen)
                if len(out) > UNROLL_LIMIT:
                    raise _Unsupported
                return
            p = patterns[k]
            for j in range(len(self.percepts.get(p.type, ()))):
                n2, s2 = dict(names), dict(static)
                if all(self.slot(s, p.type, j, n2, s2, False) for s in p.slots):
                    walk(k + 1, n2, s2, (*chosen, j))

        walk(0, {}, {}, ())
        return out

    def element(self, pattern: ast.Pattern) -> None:
        if self.combo is None:  # a structure compiled with loops
            super().element(pattern)
            return
        j = self.combo[self.elements_done]
        self.elements_done += 1
        for s in pattern.slots:
            if not self.slot(s, pattern.type, j, self.scope.names, self.static, True):
                raise AssertionError("a combination chosen now fails its static tests")

    def structure(self, form, body) -> None:
        """Emit `form` once per matching combination of entities (or, for patterns
        the compiler does not unroll, once with loops); body(ver) emits the rest."""
        try:
            combos = self.combos(form.elements)
        except _Unsupported:
            combos = None
        # Unrolled over rows, a structure of several elements meets the same row in
        # many blocks (gap-blocked over (A B C): A's in 17 x 17): what a block computes
        # from element attributes alone is kept for the blocks after it, when nothing
        # in the block skips its binds (no test that can `continue` before them).
        sharing = combos is not None and len(form.elements) >= 2 and not self.first_only
        gen = self.gen
        gen.carried = {}
        gen.sharable = (
            gen.sharable_keys(
                _straight_line(form),
                {s.value.name for p in form.elements for s in p.slots if isinstance(s.value, ast.Var)},
            )
            if sharing
            else frozenset()
        )
        for combo in combos if combos is not None else (None,):
            self.scope = _Scope()
            self.static = {}
            self.combo = combo
            self.elements_done = 0
            self.depth = 1
            start = len(self.lines)
            if self.first_only:
                self.emit("hit = False")
            body(self.match(form))
            before = self.lines[start : self.region_at]
            gen.close_region(carry=sharing and not any(_may_skip(line) for line in before))
            self.combo = None
        gen.carried, gen.sharable = {}, frozenset()
        self.depth = 1

    # ------------------------------------------------------------ the functions
    def prologue(self) -> list[str]:
        """Check the layout (row counts, presence of every named attribute, the static
        values) and read the dynamic attributes into locals."""
        lines = []
        for t_index, (etype, attrs) in enumerate(self.mentioned.items()):
            rows = self.percepts.get(etype, ())
            rows_name = f"R{t_index}"
            lines.append(f"{rows_name} = P.get({self.const(etype)}, ())")
            lines.append(f"if len({rows_name}) != {len(rows)}: return None")
            for j, row in enumerate(rows):
                r = f"r{t_index}_{j}"
                lines.append(f"{r} = {rows_name}[{j}]")
                checks = []
                for attr in sorted(attrs):
                    a = self.const(attr)
                    if attr not in row:
                        checks.append(f"{a} in {r}")
                    elif attr in self.dynamic:
                        local = self.reads.get((etype, j, attr))
                        if local is None:
                            checks.append(f"{a} not in {r}")
                        else:
                            lines.append(f"{local} = {r}.get({a}, _MISS)")
                            checks.append(f"{local} is _MISS")
                    else:
                        checks.append(f"{r}.get({a}, _MISS) != {self.lit(row[attr])}")
                if checks:
                    lines.append(f"if {' or '.join(checks)}: return None")
        return ["    " + line for line in lines]

    def function(self, name: str, params: str, opening: list[str], closing: list[str], consts: dict):
        body = self.lines
        source = "\n".join(
            [f"def {name}({params}):", *self.prologue(), *("    " + x for x in opening), *body]
            + ["    " + x for x in closing]
        )
        return _build(source + "\n", {**self.gen.consts, **_RUNTIME, **consts}, name), source


_ONCE = "    for _once in (0,):"


def _leaves(line: str) -> bool:
    """Whether a line leaves its block early (a test's `continue` or `break`)."""
    code = line.strip()
    return code.endswith((" continue", " break")) or code in ("continue", "break")


def _may_skip(line: str) -> bool:
    """Whether a line of a block can leave it early or loops (runs its body 0+ times)."""
    code = line.strip()
    return _leaves(code) or (code.startswith("for ") and code != _ONCE.strip())


_VER = re.compile(r"\bver\b")


def _straighten(lines: list[str]) -> list[str]:
    """Drop the one-pass loop around a structure's block when nothing in it leaves the
    block early (no `continue` or `break` of its own: an unrolled block whose tests
    were all decided at build time), and its `ver = 1.0` when nothing reads it."""
    starts = [k for k, line in enumerate(lines) if line == _ONCE] + [len(lines)]
    out = lines[: starts[0]]
    for a, b in zip(starts, starts[1:], strict=False):
        end = next((k for k in range(a + 1, b) if not lines[k].startswith(" " * 8)), b)
        tail, b = lines[end:b], end  # lines after the block at its own depth stay as they are
        body = lines[a + 1 : b]
        own = [line.rstrip() for line in body if line.startswith(" " * 8) and not line.startswith(" " * 9)]
        if any(_leaves(line) for line in own):
            out += lines[a:b] + tail
            continue
        body = [line[4:] for line in body]
        if "    ver = 1.0" in body and sum(1 for line in body if _VER.search(line)) == 1:
            body.remove("    ver = 1.0")
        out += body + tail
    return out


_KEEP_BETTER = "if old is None or v > old.veracity: "
_INCREMENT = re.compile(r"^(\s*)out\[(_k\d+)\] = out\.get\(\2, 0\.0\) \+ (.*)$")
_OUT = re.compile(r"\bout\b")


def _first_write(line: str) -> str:
    return line.replace(_KEEP_BETTER, "", 1) if line.lstrip().startswith(_KEEP_BETTER) else line


def _static_id(value: ast.Value | None, static: dict, allowed: frozenset) -> bool:
    """Whether a block whose ^id is `value` may yield an allowed ^id: its value from
    what the combination fixes now is allowed, or it is not fixed now."""
    if isinstance(value, ast.Var):
        return value.name not in static or static[value.name] in allowed
    if isinstance(value, ast.Tuple):
        items = []
        for item in value.items:
            if isinstance(item, ast.Var):
                if item.name not in static:
                    return True
                items.append(static[item.name])
            else:
                items.append(_constant(item))
        return tuple(items) in allowed
    return value is None or _constant(value) in allowed


class ConceptCode:
    """One concept compiled over one layout: `fn(P, T, D0 .., x0 ..)` adds its beliefs
    to table T, reading its conditions' tables D0 .. (`deps`, None when absent) and the
    dynamic attributes `reads` ((type, row, attr), in parameter order) that the layer's
    prologue has read into locals; `mentioned` is what that prologue must check. Its
    source depends only on the concept and the layout, so the full layer, every subset
    that includes the concept and the layers after learning share one compiled function."""

    __slots__ = ("concept", "fn", "source", "deps", "reads", "mentioned")

    def __init__(self, concept: ast.Concept, library, names: set[str], percepts, dynamic, belief_cls, ids=None) -> None:
        """`ids`: only the blocks that can yield these ^id values (mental simulation
        reads some concepts at a few ids only); None: all of them."""
        self.concept = concept
        cc = LayerCompiler(library, names, percepts, dynamic)
        cc.allowed, cc.head_id = ids, concept.head.get("id")
        cc.belief_cls = belief_cls
        deps = []
        for c in concept.conditions:
            t = scope_type(c)
            if t in names and t != concept.name and t not in deps:
                deps.append(t)
        self.deps = tuple(deps)
        cc.tables = {concept.name: "T", **{d: f"D{k}" for k, d in enumerate(deps)}}
        cc.idents = []
        cc.structure(concept, lambda ver: cc.head(concept, ver, "T"))
        cc.lines = _straighten(cc.lines)
        values = [cc.gen.consts.get(code, _MISS) for code in cc.idents]
        loops = any(line.lstrip().startswith("for ") and line.strip() != _ONCE.strip() for line in cc.lines)
        if not loops and _MISS not in values and len(set(values)) == len(values):
            # each block yields at most one belief, with its own ^id known now: none
            # can meet an earlier one
            cc.lines = [_first_write(line) for line in cc.lines if line.strip() != "old = T.get(ident)"]
        self.reads = tuple(cc.reads)  # insertion order: x0, x1, ...
        self.mentioned = {t: frozenset(a) for t, a in cc.mentioned.items()}
        params = ", ".join(["P", "T", *(f"D{k}" for k in range(len(deps))), *cc.reads.values()])
        self.source = f"def _concept({params}):\n" + "\n".join(cc.lines) + "\n    return None\n"
        # no combination of these entities can match: nothing to call
        self.fn = (
            _build(self.source, {**cc.gen.consts, **_RUNTIME, "_Belief": belief_cls}, "_concept") if cc.lines else None
        )


def layout_key(percepts, dynamic: frozenset) -> tuple:
    """What specialised code depends on in percepts: the dynamic attributes, and each
    entity type's rows with their static values (dynamic ones as None)."""
    return (
        dynamic,
        tuple(
            (t, tuple(tuple((a, None if a in dynamic else v) for a, v in row.items()) for row in rows))
            for t, rows in percepts.items()
        ),
    )


def _part(concept: ast.Concept, rows: dict, dynamic: frozenset) -> tuple:
    """The part of a layout a concept's code depends on: the rows of its elements'
    types (its percept conditions loop over the rows at run time; its conditions on
    concepts read belief tables)."""
    return (dynamic, tuple((t, rows.get(t)) for t in sorted({p.type for p in concept.elements})))


class Layer:
    """The belief and process layers of one knowledge base specialised to one layout:
    `infer(P)` -> predicate -> id -> Belief (utilities set), `predict(P, B)` ->
    (id, attr) -> summed increment; each returns None when P has another layout."""

    __slots__ = (
        "infer",
        "predict",
        "advance",
        "infer_source",
        "predict_source",
        "percepts",
        "dynamic",
        "owner",
        "only",
        "restrict",
    )

    def __init__(
        self,
        concepts,
        motives,
        library,
        percepts,
        dynamic: frozenset,
        belief_cls,
        names: set[str],
        *,
        utilities: dict,
        processes=None,
        predict=None,
        codes: dict | None = None,
        control_attrs: frozenset = frozenset(),
        restrict: dict | None = None,
        layout: tuple | None = None,
    ) -> None:
        """`restrict`: concept name -> the only ^id values to infer it at (None: all);
        `utilities`: motive -> its compiled function (compile_motive), shared by the
        layers of one kb; `predict`: another layer's process code for this layout, or
        None to compile `processes` here; `codes`: (concept name, or (name, ids) when
        restricted, and the part of `layout` its elements read: `_part`) -> its
        ConceptCode, shared by the layers of one kb (filled here as needed); `layout`:
        (dynamic attributes, ((entity type, its rows' static values), ...)) of
        `percepts` (pug.beliefs.Inference._layout_key), computed here when None."""
        self.percepts = percepts
        self.dynamic = dynamic
        self.owner: object = None  # the Inference that built it
        self.only: frozenset[str] | None = None  # the closed subset it infers (None: all)
        self.restrict = restrict  # concepts inferred at some ^id values only
        # beliefs: every concept in dependency order (each one call of its compiled
        # code), then the motives' utilities
        jc = LayerCompiler(library, names, percepts, dynamic)
        jc.tables = {c.name: f"T{k}" for k, c in enumerate(concepts)}
        opening = [f"{t} = {{}}" for t in jc.tables.values()]
        codes = {} if codes is None else codes
        mine: dict[str, ConceptCode] = {}  # this layer's code for each of its concepts
        if layout is None:
            layout = layout_key(percepts, dynamic)
        rows = dict(layout[1])
        for concept in concepts:
            ids = restrict.get(concept.name) if restrict else None
            key = (concept.name if ids is None else (concept.name, ids), _part(concept, rows, layout[0]))
            code = codes.get(key)
            if code is None or code.concept is not concept:
                code = codes[key] = ConceptCode(concept, library, names, percepts, dynamic, belief_cls, ids)
            mine[concept.name] = code
            for t, attrs in code.mentioned.items():
                jc.mentioned.setdefault(t, set()).update(attrs)
            if code.fn is None:
                continue
            args = ["P", jc.tables[concept.name], *(jc.tables.get(d, "None") for d in code.deps)]
            args += [jc.read(*r) for r in code.reads]
            jc.emit(f"{jc.const(code.fn)}({', '.join(args)})")
        fns = {}
        closing = ["B = {" + ", ".join(f"{jc.const(n)}: {t}" for n, t in jc.tables.items()) + "}"]
        for k, motive in enumerate(motives):
            table = jc.tables.get(motive.head.type)
            if table is None or mine[motive.head.type].fn is None:  # no beliefs to value
                continue
            fn = f"_m{k}"
            if motive not in utilities:
                utilities[motive] = compile_motive(motive, library, names)
            fns[fn] = utilities[motive]
            closing += [
                # a motive reads veracities and slots, never utilities: add as it goes
                f"for hb in {table}.values():",
                "    if hb.veracity > 0.0:",
                f"        u = {fn}(P, B, hb)",
                "        if u is not None: hb.utility += u",
            ]
        closing.append("return B")
        self.infer, self.infer_source = jc.function("_infer", "P", opening, closing, {"_Belief": belief_cls, **fns})
        if predict is not None:
            self.predict, self.predict_source = predict.predict, predict.predict_source
            self.advance = predict.advance
            return
        # processes: increments from every match (the first condition match of each)
        pc = LayerCompiler(library, names, percepts, dynamic)
        pc.tables = {n: f"B.get({pc.const(n)})" for n in names}
        for process in processes:
            pc.first_only = bool(process.conditions)
            pc.structure(process, lambda ver, p=process: _process_body(pc, p, ver))
        self.predict, self.predict_source = pc.function("_predict", "P, B", ["out = {}"], ["return out"], {})
        self.advance = _advance(library, names, percepts, dynamic, processes, control_attrs)


def _advance(library, names, percepts, dynamic, processes, control_attrs):
    """`fn(P, B, C)`: the percepts one simulated step later under controls C, exactly
    `apply_increments(P', predict(P', B))` with P' = `with_controls(P, C)` (pug.state),
    in one function with this layout's rows unrolled; None when P or C does not fit
    the layout (the caller then composes those three). Built only where every
    increment's key is known now and processes read no percepts but their elements
    (looped code would read the rows before the controls are set); else None."""
    if any(scope_type(c) not in names for p in processes for c in p.conditions):
        return None
    if any("id" not in row for rows in percepts.values() for row in rows):
        return None
    ac = _AdvanceCompiler(library, names, percepts, dynamic)
    ac.tables = {n: f"B.get({ac.const(n)})" for n in names}
    # the controls, as with_controls sets them: commanded values, else 0
    known: list[tuple] = []
    for etype, rows in percepts.items():
        ac.mentioned.setdefault(etype, set()).update(control_attrs)
        for j, row in enumerate(rows):
            for attr in sorted(control_attrs & row.keys()):
                key = (row["id"], attr)
                known.append(key)
                ac.emit(f"{ac.read(etype, j, attr)} = C.get({ac.const(key)}, 0.0)")
    ac.emit("out = {}")
    for process in processes:
        ac.first_only = bool(process.conditions)
        ac.structure(process, lambda ver, p=process: _process_body(ac, p, ver))
    if ac.unknown:
        return None
    ac.lines = _straighten(ac.lines)
    sums: dict[tuple, str] = {}  # key -> the local summing its increments
    if not any(line.lstrip().startswith("for ") for line in ac.lines):
        # straight code: each increment line runs once, in order, so its key's sum can
        # be a local, 0.0 + d1 + d2 ... exactly as out.get(k, 0.0) + d adds them
        lines = []
        for line in ac.lines:
            m = _INCREMENT.match(line)
            if m is not None and m.group(2) in ac.key_names:
                key = ac.key_names[m.group(2)]
                first = key not in sums
                local = sums.setdefault(key, f"s{len(sums)}")
                line = f"{m.group(1)}{local} = {'0.0' if first else local} + {m.group(3)}"
            lines.append(line)
        lines = [line for line in lines if line.strip() != "out = {}"]
        if any(_OUT.search(line) for line in lines):
            sums = {}  # some increment still goes through out: keep them all there
        else:
            ac.lines = lines
    # the next rows: each attribute an increment may change, from the controlled rows
    rows_code = []
    for t_index, (etype, rows) in enumerate(percepts.items()):
        ac.mentioned[etype].update(attr for (ident, attr) in ac.keys)
        out_rows = []
        for j, row in enumerate(rows):
            r = f"r{t_index}_{j}"
            changes = []
            for attr in row:
                key = (row["id"], attr)
                controlled = attr in control_attrs
                if not controlled and key not in ac.keys:
                    continue
                base = ac.read(etype, j, attr) if controlled else f"{r}[{ac.const(attr)}]"
                if key in sums:
                    base = f"{base} + {sums[key]}"
                elif key in ac.keys:
                    d = ac.fresh("d")
                    ac.emit(f"{d} = out.get({ac.const(key)})")
                    base = f"({base} if {d} is None else {base} + {d})"
                changes.append(f"{ac.const(attr)}: {base}")
            out_rows.append(f"{{**{r}, {', '.join(changes)}}}" if changes else r)
        rows_code.append(f"{ac.const(etype)}: [{', '.join(out_rows)}]")
    ac.depth = 1
    opening = [
        f"if tuple(P) != {ac.const(tuple(percepts))}: return None",
        "for _c in C:",
        f"    if _c not in {ac.const(frozenset(known))}: return None",
    ]
    fn, _source = ac.function("_advance", "P, B, C", opening, ["return {" + ", ".join(rows_code) + "}"], {})
    return fn


class _AdvanceCompiler(LayerCompiler):
    """The process code of a layout, noting every increment's key (all known now, or
    `unknown`)."""

    def __init__(self, *args) -> None:
        super().__init__(*args)
        self.keys: set[tuple] = set()
        self.key_names: dict[str, tuple] = {}  # the constant naming a key -> the key
        self.unknown = False

    def key_code(self, value, ident: str, attr: str) -> str:
        known, v = self.known_value(value, self.scope)
        code = super().key_code(value, ident, attr)
        if known:
            self.keys.add((v, attr))
            self.key_names[code] = (v, attr)
        else:
            self.unknown = True
        return code

    def structure(self, form, body) -> None:
        try:
            self.combos(form.elements)
        except _Unsupported:
            self.unknown = True  # looped code reads the rows themselves
        super().structure(form, body)


def _process_body(pc: LayerCompiler, process: ast.Process, ver: str) -> None:
    pc.changes(process, ver if process.conditions else None)
    if pc.first_only:
        pc.emit("hit = True")
        pc.emit("break")
