"""Expressions compiled once into Python functions, and a plain tree walker.

`compile_expr` turns a *validated* AST into Python source built only from our own
templates (operators, primitive names, numeric literals, quoted symbols) — never from
text a user wrote — and compiles it once. The walker `evaluate` is the reference
semantics: it runs when a compiled expression faults, to name the exact
sub-expression and the bindings in the error, and it is the benchmark's baseline.

Forms (the margin shows the syntax):
    (+ a b ...) (- a) (- a b ...) (* a b ...) (/ a b ...)      arithmetic
    (< a b) (<= a b) (> a b) (>= a b) (= a b) (/= a b)          comparison
    (and a ...) (or a ...) (not a)                              logic
    (cond (test value) ... (t value))  (if test then else)      choice
    (abs a) (min a ...) (max a ...) (sqrt a) (exp a) (log a) (expt a b)
    (sin a) (cos a) (tan a) (asin a) (acos a) (atan a) (atan2 y x)    radians
    (sind a) (cosd a) (tand a) (asind a) (acosd a) (atand a) (atan2d y x)  degrees
    (radians a) (degrees a) (wrap180 a) (sign a) (clamp x lo hi) (floor a)
    (f a ...)                                                   a user `function`
"""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Callable, Mapping

from pug.errors import PugError
from pug.syntax import ast


def _wrap180(a: float) -> float:
    """An angle in degrees brought into (-180, 180]."""
    r = math.fmod(a + 180.0, 360.0)
    if r <= 0.0:
        r += 360.0
    return r - 180.0


def _sign(a: float) -> float:
    return 1.0 if a > 0 else (-1.0 if a < 0 else 0.0)


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


# name -> (min arity, max arity or None, python callable)
FUNCTIONS: dict[str, tuple[int, int | None, Callable]] = {
    "abs": (1, 1, abs),
    "min": (1, None, min),
    "max": (1, None, max),
    "sqrt": (1, 1, math.sqrt),
    "exp": (1, 1, math.exp),
    "log": (1, 1, math.log),
    "expt": (2, 2, math.pow),
    "sin": (1, 1, math.sin),
    "cos": (1, 1, math.cos),
    "tan": (1, 1, math.tan),
    "asin": (1, 1, math.asin),
    "acos": (1, 1, math.acos),
    "atan": (1, 1, math.atan),
    "atan2": (2, 2, math.atan2),
    "sind": (1, 1, lambda a: math.sin(math.radians(a))),
    "cosd": (1, 1, lambda a: math.cos(math.radians(a))),
    "tand": (1, 1, lambda a: math.tan(math.radians(a))),
    "asind": (1, 1, lambda a: math.degrees(math.asin(a))),
    "acosd": (1, 1, lambda a: math.degrees(math.acos(a))),
    "atand": (1, 1, lambda a: math.degrees(math.atan(a))),
    "atan2d": (2, 2, lambda y, x: math.degrees(math.atan2(y, x))),
    "radians": (1, 1, math.radians),
    "degrees": (1, 1, math.degrees),
    "wrap180": (1, 1, _wrap180),
    "sign": (1, 1, _sign),
    "clamp": (3, 3, _clamp),
    "floor": (1, 1, math.floor),
}

_D2R = math.pi / 180.0
_R2D = 180.0 / math.pi
# degree functions the code generator inlines: name -> (radian function, takes degrees)
_DEGREES = {
    "sind": (math.sin, True),
    "cosd": (math.cos, True),
    "tand": (math.tan, True),
    "asind": (math.asin, False),
    "acosd": (math.acos, False),
    "atand": (math.atan, False),
}

ARITHMETIC = {"+": (0, None), "-": (1, None), "*": (0, None), "/": (1, None)}
COMPARISON = {"<": "<", "<=": "<=", ">": ">", ">=": ">=", "=": "==", "/=": "!="}
LOGIC = {"and": (0, None), "or": (0, None), "not": (1, 1)}
SPECIAL = {"if": (3, 3)}

PRIMITIVES: dict[str, tuple[int, int | None]] = {
    **ARITHMETIC,
    **{k: (2, 2) for k in COMPARISON},
    **LOGIC,
    **SPECIAL,
    **{k: (lo, hi) for k, (lo, hi, _) in FUNCTIONS.items()},
}

TRUE_SYMBOLS = {"t"}

# what evaluating an expression may raise: a fault, reported with its position by
# `Compiled`, counted as no value by the learner's maximiser
FAULTS = (ZeroDivisionError, ValueError, OverflowError, TypeError, KeyError)


class RuntimeFault(PugError):
    """A fault inside a user's expression at run time (e.g. division by zero)."""


class Compiled:
    """A compiled expression: call with a mapping of variable names to values. The
    Python function is generated on the first call (many expressions, e.g. those of
    the reference matcher, are never evaluated in a run; generating them all each time
    the kb is recompiled after learning was a good part of a short run)."""

    __slots__ = ("expr", "library", "_fn")

    def __init__(self, expr: ast.Expr, library: FunctionLibrary) -> None:
        self.expr = expr
        self.library = library
        self._fn: Callable[[Mapping], object] | None = None

    @property
    def fn(self) -> Callable[[Mapping], object]:
        if self._fn is None:
            gen = _Gen(self.library)
            body = gen.gen(self.expr)
            self._fn = _build(f"def _f(_e):\n    return {body}\n", gen.consts)
        return self._fn

    def quiet(self, env: Mapping) -> object:
        """The value, or None where evaluating faults: for a caller that drops faults
        (the learner's maximiser), without `__call__`'s walk to report where. NaN is
        returned as it is."""
        try:
            return (self._fn or self.fn)(env)
        except FAULTS:
            return None

    def __call__(self, env: Mapping) -> object:
        try:
            value = (self._fn or self.fn)(env)
        except FAULTS:
            # rerun the reference walker, which raises with the exact position
            evaluate(self.expr, env, self.library)
            raise
        if value != value:  # NaN
            raise RuntimeFault(self.expr.span, f"expression is not a number (NaN){_bindings(env)}")
        return value


class FunctionLibrary:
    """The user's `function` forms, each compiled once, callable from expressions."""

    def __init__(self, functions: Mapping[str, ast.Function], previous: FunctionLibrary | None = None) -> None:
        """`previous`: the library of the kb before it grew (learning adds functions,
        never changes one): a function whose form and callees are unchanged keeps its
        compiled code, so code built over it stays valid (`kept`)."""
        self.forms = dict(functions)
        self.compiled: dict[str, Callable] = {}
        self.kept: set[str] = set()
        for name in self._order():
            form = self.forms[name]
            if (
                previous is not None
                and previous.forms.get(name) is form
                and name in previous.compiled
                and all(c in self.kept for c in calls(form.body) if c in self.forms)
            ):
                self.compiled[name] = previous.compiled[name]
                self.kept.add(name)
                continue
            self.compiled[name] = self._compiled(form)

    def _compiled(self, form: ast.Function) -> Callable:
        """form's code: the code compiled for the same form object before, in any
        library, when each function it calls is that same code too (its generated code
        holds its callees' functions and reads nothing else of the library). A sweep's
        instances and the learner's own libraries share the loaded forms, and learned
        forms are shared once printed (`KnowledgeBase.learn`), so each compiles once."""
        callees = tuple(self.compiled.get(op) for op in sorted(calls(form.body)))
        hit = _FUNCTIONS.get(id(form))
        if hit is not None and hit[0] is form and hit[1] == callees:
            return hit[2]
        fn = _compile_function(form, self)
        if len(_FUNCTIONS) >= FUNCTIONS_KEPT:
            _FUNCTIONS.pop(next(iter(_FUNCTIONS)))
        _FUNCTIONS[id(form)] = (form, callees, fn)  # holding form keeps its id unused
        return fn

    def _order(self) -> list[str]:
        """User functions in dependency order (callees first); cycles are left to the checker."""
        order: list[str] = []
        seen: set[str] = set()

        def visit(name: str, stack: tuple[str, ...]) -> None:
            if name in seen or name in stack or name not in self.forms:
                return
            for callee in sorted(calls(self.forms[name].body)):
                visit(callee, (*stack, name))
            seen.add(name)
            order.append(name)

        for name in self.forms:
            visit(name, ())
        return order


_FUNCTIONS: dict[int, tuple] = {}  # id(form) -> (form, its callees' code, its code)
FUNCTIONS_KEPT = 1024


def calls(expr: ast.Expr) -> set[str]:
    """Names of all operators called anywhere in an expression."""
    out: set[str] = set()

    def walk(e: ast.Expr) -> None:
        if isinstance(e, ast.Call):
            out.add(e.op)
            for a in e.args:
                walk(a)
        elif isinstance(e, ast.Cond):
            for c in e.clauses:
                walk(c.test)
                walk(c.value)

    walk(expr)
    return out


_FLOAT_FUNCTIONS = {"sqrt", "exp", "log", "expt", "radians", "degrees", "wrap180", "sign", *_DEGREES}
_FLOAT_FUNCTIONS |= {"sin", "cos", "tan", "asin", "acos", "atan", "atan2", "atan2d"}


def float_typed(e: ast.Expr) -> bool:
    """True when the expression, if it evaluates at all, gives a float (so generated code
    need not convert it): float literals, true division, float functions, and
    arithmetic, abs, min, max and choices whose operands are all such."""
    match e:
        case ast.Num(value=v):
            return isinstance(v, float)
        case ast.Cond(clauses=cs):
            return all(float_typed(c.value) for c in cs)
        case ast.Call(op="if", args=(_, a, b)):
            return float_typed(a) and float_typed(b)
        case ast.Call(op="/", args=args):
            return len(args) >= 1
        case ast.Call(op=op, args=args) if op in _FLOAT_FUNCTIONS:
            return True
        case ast.Call(op="+" | "-" | "*", args=args) if len(args) >= 2:
            return any(float_typed(a) for a in args)  # float op number is a float
        case ast.Call(op="-" | "abs", args=(a,)):
            return float_typed(a)
        case ast.Call(op="min" | "max" | "clamp", args=args):
            return all(float_typed(a) for a in args)
    return False


# ---------------------------------------------------------------- code generation


class _Region:
    """Where one evaluation's common sub-expressions may be shared: the expressions
    evaluated one after another in straight-line code (one expression, or a
    structure's binds and veracity in pug.joins)."""

    __slots__ = ("counts", "avail", "carried")

    def __init__(self, counts: dict[int, int], carried: dict[int, str]) -> None:
        self.counts = counts  # structural key -> occurrences (variables by name)
        self.avail: dict[int, str] = {}  # exact key -> temporary already assigned
        self.carried = carried  # the same, assigned before the region (read only here)


class _Gen:
    """AST -> Python expression source, using only our own templates.

    Common sub-expressions: every pug expression is pure, so a sub-expression met again
    where its first evaluation has certainly run (earlier in strict argument order, in
    an earlier cond test, an if's test, and/or's first argument) is read from the
    temporary its first evaluation assigned (``(_t3 := ...)``). An occurrence inside a
    branch makes its value available only within that branch, so nothing is ever
    evaluated that the plain code would not evaluate: a guarded division stays guarded.
    The learned functions repeat their inner functions' calls many times over."""

    def __init__(self, library: FunctionLibrary | None, local_params: tuple[str, ...] = ()) -> None:
        self.library = library
        self.consts: dict[str, object] = {}
        self._const_names: dict[int, str] = {}  # id(value) -> name, for objects named once
        self.params = {p: f"_p{i}" for i, p in enumerate(local_params)}
        self.temps = 0
        self._interned: dict[tuple, int] = {}
        self._region: _Region | None = None
        # id(node) -> structural key; nodes outlive the generator (they are the kb's)
        self._pkeys: dict[int, int] = {}
        self._counted: dict[tuple, dict[int, int]] = {}  # region's expressions -> counts
        self._ekeys: dict[int, int] = {}  # id(node) -> exact key, for the current gen()
        # sharing across the unrolled blocks of one structure (pug.joins): structural
        # keys of the sub-expressions worth a temporary even when met once in a block
        # (they read element attributes only, so a later block over the same rows
        # computes them again), and the temporaries earlier blocks certainly assigned
        self.sharable: frozenset[int] = frozenset()
        self.carried: dict[int, str] = {}

    def const(self, value: object) -> str:
        if callable(value):  # a function named once, so its calls compare equal
            name = self._const_names.get(id(value))
            if name is not None:
                return name
        name = f"_k{len(self.consts)}"
        self.consts[name] = value
        if callable(value):
            self._const_names[id(value)] = name
        return name

    # ------------------------------------------------------------ common sub-expressions
    def open_region(self, exprs) -> None:
        """Share common sub-expressions among `exprs`, generated next in this order."""
        exprs = tuple(exprs)
        ids = tuple(map(id, exprs))  # the same structure, unrolled per entity combination
        counts = self._counted.get(ids)
        if counts is None:
            counts = self._counted[ids] = {}
            for e in exprs:
                self._count(e, counts)
        self._region = _Region(counts, self.carried)

    def close_region(self, *, carry: bool = False) -> None:
        """End the region; with `carry`, what it certainly computed stays available to
        the regions opened after it (the region ran whenever the code after it runs)."""
        region, self._region = self._region, None
        if carry and region is not None:
            self.carried.update(region.avail)

    def sharable_keys(self, exprs, variables: set[str]) -> frozenset[int]:
        """Structural keys of the sub-expressions of `exprs` (calls and conds) that read
        only `variables`: worth keeping in a temporary for a later block to read."""
        out: set[int] = set()

        def walk(e: ast.Expr) -> set[str] | None:  # its variables, None once it reads another
            match e:
                case ast.Var(name=n):
                    return {n} if n in variables else None
                case ast.Call(args=args):
                    parts = [walk(a) for a in args]
                case ast.Cond(clauses=clauses):
                    parts = [walk(x) for c in clauses for x in (c.test, c.value)]
                case _:
                    return set()
            if any(p is None for p in parts):
                return None
            seen = set().union(*parts)
            if seen:  # constants alone are as cheap to recompute as to read
                out.add(self._key(e, self._pkeys, None))
            return seen

        for e in exprs:
            walk(e)
        return frozenset(out)

    def _count(self, e: ast.Expr, counts: dict[int, int]) -> int:
        k = self._key(e, self._pkeys, None)
        counts[k] = counts.get(k, 0) + 1
        match e:
            case ast.Call(args=args):
                for a in args:
                    self._count(a, counts)
            case ast.Cond(clauses=clauses):
                for c in clauses:
                    self._count(c.test, counts)
                    self._count(c.value, counts)
        return k

    def _key(self, e: ast.Expr, memo: dict[int, int], params: dict | None) -> int:
        """A small int standing for the expression's structure, spans ignored. With
        `params`, variables are keyed by the local they read (exact: the same key
        is the same value in one evaluation); without, by name."""
        k = memo.get(id(e))
        if k is not None:
            return k
        match e:
            case ast.Num(value=v):
                t: tuple = ("n", type(v).__name__, repr(v))
            case ast.Var(name=n):
                t = ("v", n) if params is None else ("v", params[n]) if n in params else ("e", n)
            case ast.Sym(name=n):
                t = ("s", n)
            case ast.Str(value=v):
                t = ("q", v)
            case ast.Call(op=op, args=args):
                t = ("c", op, *(self._key(a, memo, params) for a in args))
            case ast.Cond(clauses=clauses):
                t = ("k", *((self._key(c.test, memo, params), self._key(c.value, memo, params)) for c in clauses))
            case _:
                t = ("?", id(e))
        k = self._interned.setdefault(t, len(self._interned))
        memo[id(e)] = k
        return k

    def gen(self, e: ast.Expr) -> str:
        """Python for `e`, sharing its common sub-expressions (and, in an open region,
        those of the expressions generated before it there)."""
        self._ekeys = {}
        if self._region is not None:
            return self._gen(e)
        self.open_region([e])
        try:
            return self._gen(e)
        finally:
            self.close_region()

    def _gen(self, e: ast.Expr) -> str:
        region = self._region
        if region is not None and isinstance(e, (ast.Call, ast.Cond)):
            k = self._key(e, self._pkeys, None)
            if region.counts.get(k, 0) >= 2 or k in self.sharable:
                exact = self._key(e, self._ekeys, self.params)
                name = region.avail.get(exact) or region.carried.get(exact)
                if name is not None:
                    return name
                code = self._plain(e)
                if self._is_constant(code):  # folded (`_fold`): nothing to keep
                    return code
                self.temps += 1
                name = f"_t{self.temps}"
                region.avail[exact] = name  # from here on, its value is known
                return f"({name} := {code})"
        return self._plain(e)

    def _branch(self, e: ast.Expr) -> str:
        """Code for an expression evaluated only sometimes: what it computes is not
        available after it."""
        region = self._region
        if region is None:
            return self._gen(e)
        saved = dict(region.avail)
        try:
            return self._gen(e)
        finally:
            region.avail = saved

    def _plain(self, e: ast.Expr) -> str:
        match e:
            case ast.Num(value=v):
                return repr(float(v)) if isinstance(v, float) else repr(int(v))
            case ast.Var(name=n):
                if n in self.params:
                    return self.params[n]
                return f"_e[{self.const(n)}]"
            case ast.Sym(name=n):
                if n.startswith("$"):  # $MISMATCH and other values the architecture supplies
                    return f"_e[{self.const(n)}]"
                return "True" if n in TRUE_SYMBOLS else self.const(n)
            case ast.Str(value=v):
                return self.const(v)
            case ast.Cond(clauses=clauses):
                # generated in evaluation order: the first test always runs; a later
                # test only when those before it failed, a value only when its test held
                parts: list[tuple[str | None, str]] = []
                region = self._region
                after = dict(region.avail) if region is not None else None
                for k, clause in enumerate(clauses):
                    if isinstance(clause.test, ast.Sym) and clause.test.name in TRUE_SYMBOLS:
                        parts.append((None, self._branch(clause.value)))
                        break
                    test = self._gen(clause.test) if k == 0 else self._later(clause.test)
                    if k == 0 and region is not None:
                        after = dict(region.avail)
                    parts.append((test, self._branch(clause.value)))
                if region is not None:
                    region.avail = after  # only the first test is sure to have run
                out = f"_nomatch({self.const(e)})"
                for test, value in reversed(parts):
                    out = f"({value})" if test is None else f"(({value}) if ({test}) else {out})"
                return out
            case ast.Call(op="and" | "or" | "if", args=args) if args:
                # the first argument always runs, the others only sometimes
                first = self._gen(args[0])
                region = self._region
                saved = dict(region.avail) if region is not None else None
                if e.op == "if":
                    rest = [self._branch(a) for a in args[1:]]
                else:  # each later argument runs after the ones before it
                    rest = [self._gen(a) for a in args[1:]]
                if region is not None:
                    region.avail = saved
                return self.call(e.op, [first, *rest])
            case ast.Call(op=op, args=args):
                return self.call(op, [self._gen(a) for a in args])
        raise TypeError(f"not an expression: {e!r}")

    def _fold(self, op: str, args: list[str]) -> str | None:
        """Arithmetic over values known now (literals, the entities' static attributes
        that pug.joins names as constants), done here once with the operations the code
        would do, in its order, so the value is the same; None when any argument is
        read at run time, or the operation fails (the run then reports it)."""
        values = []
        for code in args:
            value = self.consts.get(code, _MISS) if code.startswith("_k") else _literal(code)
            if value.__class__ not in (float, int):
                return None
            values.append(value)
        if not values:
            return None
        try:
            if len(values) == 1 and op in ("-", "/"):
                result = -values[0] if op == "-" else 1.0 / values[0]
            else:
                result = values[0]
                for v in values[1:]:
                    result = _FOLD[op](result, v)
        except ArithmeticError:
            return None
        return self.const(result)  # a named constant: the source stays the same for other values

    def _is_constant(self, code: str) -> bool:
        """Whether code is a literal or a named constant's value (reading it is free)."""
        if code.startswith("_k"):
            return code in self.consts and not callable(self.consts[code])
        return _literal(code) is not _MISS

    def _later(self, e: ast.Expr) -> str:
        """A later cond test: it runs after the earlier tests, and before the rest of the
        cond, so what it computes stays available through the cond (restored after)."""
        return self._gen(e)

    def call(self, op: str, args: list[str]) -> str:
        if op in ARITHMETIC:
            folded = self._fold(op, args)
            if folded is not None:
                return folded
            if op == "+":
                return "(" + " + ".join(args) + ")" if args else "0"
            if op == "*":
                return "(" + " * ".join(args) + ")" if args else "1"
            if op == "-":
                return f"(-{args[0]})" if len(args) == 1 else "(" + " - ".join(args) + ")"
            if op == "/":
                return f"(1.0 / {args[0]})" if len(args) == 1 else "(" + " / ".join(args) + ")"
        if op in COMPARISON:
            return f"({args[0]} {COMPARISON[op]} {args[1]})"
        if op == "and":
            return "(" + " and ".join(args) + ")" if args else "True"
        if op == "or":
            return "(" + " or ".join(args) + ")" if args else "False"
        if op == "not":
            return f"(not {args[0]})"
        if op == "if":
            return f"(({args[1]}) if ({args[0]}) else ({args[2]}))"
        if op in ("min", "max") and len(args) == 2:
            # inlined: max(a, b) is b if b > a else a (min: b if b < a else a), each
            # argument evaluated once, in order, into a temporary
            test = "<" if op == "max" else ">"
            # a constant is read again where needed; anything else goes into a temporary
            a, b = (x if self._is_constant(x) else None for x in args)
            if a is None:
                self.temps += 1
                a, first = f"_t{self.temps}", f"(_t{self.temps} := {args[0]})"
            else:
                first = a
            if b is None:
                self.temps += 1
                b, second = f"_t{self.temps}", f"(_t{self.temps} := {args[1]})"
            else:
                second = b
            return f"({b} if {first} {test} {second} else {a})"
        if op in _DEGREES and len(args) == 1:
            # inlined: math.radians(a) is a * (pi / 180) exactly, math.degrees(r) r * (180 / pi)
            fn, into = _DEGREES[op]
            if into:
                return f"{self.const(fn)}(({args[0]}) * {_D2R!r})"
            return f"({self.const(fn)}({args[0]}) * {_R2D!r})"
        if op == "atan2d":  # inlined as the other degree functions are
            return f"({self.const(math.atan2)}({args[0]}, {args[1]}) * {_R2D!r})"
        if op in FUNCTIONS:
            return f"{self.const(FUNCTIONS[op][2])}({', '.join(args)})"
        if self.library is not None and op in self.library.compiled:
            return f"{self.const(self.library.compiled[op])}({', '.join(args)})"
        raise PugError(None, f"unknown operator '{op}'")


def _nomatch(cond: ast.Cond):
    raise ValueError("no cond clause applies")


_MISS = object()
_FOLD = {"+": operator.add, "-": operator.sub, "*": operator.mul, "/": operator.truediv}
_NUMBER = re.compile(r"-?[0-9]+(\.[0-9]*)?([eE][-+]?[0-9]+)?")


def _literal(code: str) -> object:
    """The number a literal's code stands for (as _Gen._plain writes it), else _MISS."""
    if not _NUMBER.fullmatch(code):
        return _MISS
    return int(code) if code.lstrip("-").isdigit() else float(code)


_TEMPORARY = re.compile(r"\b_t[0-9]+\b")
_ASSIGNED = re.compile(r"\((_t[0-9]+) := ")


def _without_unread_temporaries(source: str) -> str:
    """Drop the `(_tN := ...)` assignments of temporaries nothing reads: a shared
    sub-expression whose later occurrences all fell in branches, or were folded."""
    seen: dict[str, int] = {}
    for name in _TEMPORARY.findall(source):
        seen[name] = seen.get(name, 0) + 1
    if all(n > 1 for n in seen.values()):
        return source
    return _ASSIGNED.sub(lambda m: "(" if seen[m.group(1)] == 1 else m.group(0), source)


_CODE: dict[tuple[str, str], object] = {}  # generated source -> its code object
CODE_KEPT = 2048


def _build(source: str, consts: dict[str, object], name: str = "_f") -> Callable:
    """Define `name` from generated source, with `consts` as its globals. The code
    object is kept by source text: the same structures over entities of the same
    shape (a sweep's instances, a kb recompiled after learning) give the same text and
    differ only in the constants, so Python compiles each text once."""
    code = _CODE.get((source, name))
    if code is None:
        code = compile(_without_unread_temporaries(source), f"<pug:{name}>", "exec")  # our own generated code
        if len(_CODE) >= CODE_KEPT:
            _CODE.pop(next(iter(_CODE)))
        _CODE[(source, name)] = code
    namespace: dict[str, object] = {"_nomatch": _nomatch, **consts, "__builtins__": {}}
    exec(code, namespace)
    return namespace[name]  # type: ignore[return-value]


def compile_expr(expr: ast.Expr, library: FunctionLibrary) -> Compiled:
    return Compiled(expr, library)


def _compile_function(form: ast.Function, library: FunctionLibrary) -> Callable:
    gen = _Gen(library, form.params)
    body = gen.gen(form.body)
    params = ", ".join(gen.params[p] for p in form.params)
    fn = _build(f"def _f({params}):\n    return {body}\n", gen.consts)
    return fn


# ---------------------------------------------------------------- reference walker


def _bindings(env: Mapping) -> str:
    if not env:
        return ""
    shown = ", ".join(
        f"?{k}={_show(v)}"
        for k, v in sorted(env.items(), key=lambda kv: str(kv[0]))
        if not str(k).startswith("$") or k == "$MISMATCH"
    )
    return f" (with {shown})" if shown else ""


def _show(v: object) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def evaluate(expr: ast.Expr, env: Mapping, library: FunctionLibrary | None = None) -> object:
    """Evaluate by walking the tree; faults become RuntimeFault at the sub-expression."""
    return _Walker(env, library).walk(expr)


class _Walker:
    def __init__(self, env: Mapping, library: FunctionLibrary | None) -> None:
        self.env = env
        self.library = library

    def fault(self, e: ast.Expr, message: str) -> RuntimeFault:
        return RuntimeFault(e.span, message + _bindings(self.env))

    def walk(self, e: ast.Expr) -> object:
        match e:
            case ast.Num(value=v):  # 3.0
                return v
            case ast.Var(name=n):  # ?d
                if n not in self.env:
                    raise self.fault(e, f"variable ?{n} is not bound")
                return self.env[n]
            case ast.Sym(name=n):  # t, target, $MISMATCH
                if n.startswith("$"):
                    if n not in self.env:
                        raise self.fault(e, f"{n} has no value here")
                    return self.env[n]
                return True if n in TRUE_SYMBOLS else n
            case ast.Str(value=v):  # "text"
                return v
            case ast.Cond(clauses=clauses):  # (cond (test value) ...)
                for c in clauses:
                    if self.walk(c.test):
                        return self.walk(c.value)
                raise self.fault(e, "no cond clause applies")
            case ast.Call(op=op, args=args):  # (op arg ...)
                return self.call(e, op, args)
        raise TypeError(f"not an expression: {e!r}")

    def call(self, e: ast.Call, op: str, args: tuple[ast.Expr, ...]) -> object:
        if op == "and":
            result: object = True
            for a in args:
                result = self.walk(a)
                if not result:
                    return result
            return result
        if op == "or":
            result = False
            for a in args:
                result = self.walk(a)
                if result:
                    return result
            return result
        if op == "if":
            return self.walk(args[1]) if self.walk(args[0]) else self.walk(args[2])
        values = [self.walk(a) for a in args]
        try:
            return self.apply(e, op, values, args)
        except ZeroDivisionError:
            raise self.fault(e, "division by zero") from None
        except OverflowError:
            raise self.fault(e, f"numeric overflow in ({op} ...)") from None
        except ValueError:
            raise self.fault(e, f"({op} ...) is undefined for {', '.join(_show(v) for v in values)}") from None
        except TypeError:
            raise self.fault(e, f"({op} ...) cannot take {', '.join(_show(v) for v in values)}") from None

    def apply(self, e: ast.Call, op: str, values: list, args) -> object:
        if op == "+":
            return sum(values) if values else 0
        if op == "*":
            return math.prod(values)
        if op == "-":
            return -values[0] if len(values) == 1 else values[0] - sum(values[1:])
        if op == "/":
            if len(values) == 1:
                return 1.0 / values[0]
            out = values[0]
            for v in values[1:]:
                out = out / v
            return out
        if op in COMPARISON:
            a, b = values
            return {"<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b, "=": a == b, "/=": a != b}[op]
        if op == "not":
            return not values[0]
        if op in FUNCTIONS:
            return FUNCTIONS[op][2](*values)
        if self.library is not None and op in self.library.forms:
            form = self.library.forms[op]
            return _Walker(dict(zip(form.params, values, strict=True)), self.library).walk(form.body)
        raise self.fault(e, f"unknown operator '{op}'")
