"""Concepts, motives and processes compiled into single Python functions.

The generic matcher in pug.beliefs walks patterns with dictionaries and generators;
this module generates, once per structure, nested loops over the percepts of each
element's type, with attribute tests, belief look-ups for conditions, the binds and
the veracity as straight-line code over local variables. Like pug.expr, the source is
built only from our own templates over the validated AST. When generated code faults,
the caller reruns the generic path, which reports the exact expression and bindings.
"""

from __future__ import annotations

from pug.expr import FunctionLibrary, _build, _Gen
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

    def __init__(self, library: FunctionLibrary, concept_names: set[str]) -> None:
        self.library = library
        self.concept_names = concept_names
        self.lines: list[str] = []
        self.scope = _Scope()
        self.gen = _Gen(library)
        self.depth = 1
        self.counter = 0

    # ------------------------------------------------------------ emit helpers
    def emit(self, line: str) -> None:
        self.lines.append("    " * self.depth + line)

    def const(self, value: object) -> str:
        return self.gen.const(value)

    def expr(self, e: ast.Expr) -> str:
        self.gen.params = dict(self.scope.names)
        return self.gen.gen(e)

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
        self.emit(f"for {e} in P.get({self.const(pattern.type)}, ()):")
        self.depth += 1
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
                self.element(pattern)
            self.emit(f"{out} = {ver}")
            return out
        table = f"B.get({self.const(pattern.type)})"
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
        self.emit(f"for {b} in {source}:")
        self.depth += 1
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
        self.binds(form.binds)
        return ver

    def build(self, name: str, params: str, consts: dict) -> object:
        source = f"def {name}({params}):\n" + "\n".join(self.lines) + "\n"
        return _build(source, {**self.gen.consts, **consts}, name)


_constant = ast.constant_value


def _num(v):
    if v.__class__ is float:
        return v
    if v.__class__ is bool:
        return 1.0 if v else 0.0
    if v.__class__ is int:
        return float(v)
    raise TypeError("not a number")


_RUNTIME = {"_MISS": _MISS, "_one": _one, "_all": _all, "_num": _num, "tuple": tuple, "len": len}


def compile_concept(concept: ast.Concept, library: FunctionLibrary, concept_names: set[str], belief_cls):
    """fn(P, B, table) adding this concept's beliefs to table (id -> Belief)."""
    jc = JoinCompiler(library, concept_names)
    ver = jc.match(concept)
    if concept.veracity is not None:
        jc.emit(f"own = _num({jc.expr(concept.veracity)})")
        jc.emit("own = 0.0 if own < 0.0 else (1.0 if own > 1.0 else own)")
        jc.emit(f"v = own if own < {ver} else {ver}")
    else:
        jc.emit(f"v = {ver}")
    slots = []
    for slot in concept.head.slots:
        if isinstance(slot.value, ast.Tuple):
            code = jc.id_code(slot.value, jc.scope)
        elif isinstance(slot.value, ast.Var):
            code = jc.scope.names.get(slot.value.name, "None")
        else:
            code = jc.const(_constant(slot.value))
        slots.append(f"{jc.const(slot.attr)}: {code or 'None'}")
    jc.emit("slots = {" + ", ".join(slots) + "}")
    jc.emit(f"ident = slots.get({jc.const('id')})")
    jc.emit("old = table.get(ident)")
    jc.emit(f"if old is None or v > old.veracity: table[ident] = _Belief({jc.const(concept.name)}, ident, slots, v)")
    return jc.build("_infer", "P, B, table", {**_RUNTIME, "_Belief": belief_cls})


def compile_motive(motive: ast.Motive, library: FunctionLibrary, concept_names: set[str]):
    """fn(P, B, hb) -> this motive's utility for head belief hb (None if it does not apply)."""
    jc = JoinCompiler(library, concept_names)
    ver = jc.match(motive, (motive.head, "hb.slots"))
    jc.emit(f"return _num({jc.expr(motive.function)}) * hb.veracity * {ver}")
    jc.depth = 1
    jc.emit("return None")
    return jc.build("_utility", "P, B, hb", _RUNTIME)


def compile_process(process: ast.Process, library: FunctionLibrary, concept_names: set[str]):
    """fn(P, B, out) adding this process's increments to out[(id, attr)] (processes
    with :conditions use the generic path, which counts each element match once)."""
    jc = JoinCompiler(library, concept_names)
    jc.match(process)
    for change in process.changes:
        ident = jc.id_code(change.get("id"), jc.scope) or "None"
        for slot in change.slots:
            if slot.attr == "id":
                continue
            k = jc.fresh("k")
            jc.emit(f"{k} = ({ident}, {jc.const(slot.attr)})")
            jc.emit(f"out[{k}] = out.get({k}, 0.0) + {jc.expr(slot.value)}")
    return jc.build("_increments", "P, B, out", _RUNTIME)
