"""Variables and what binds them: the one statement of the binding rules of .pug
(docs/language.md, "Variables and binding"), over the AST alone.

A variable is bound by an :elements pattern, a :conditions pattern not inside
(not ...), a motive's head (matched against beliefs), a skill's :target ^id (matched
against the goal it serves) and, in order, the entries of :binds. Head arguments of
skills and processes are not binders. The checker (pug/check/) walks these rules to
report unbound variables; the state layer (pug/state.py) asks which variables only
:conditions bind; the learner (pug/learn/) reads which variables an expression uses and
a head's ^id binds.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

from pug.syntax import ast

# the binders of a form, in the order they are tried: a variable is "bound by" the first
ELEMENTS, HEAD, TARGET, CONDITIONS, BINDS = ":elements", "head", ":target", ":conditions", ":binds"


def pattern_vars(pattern: ast.Pattern) -> dict[str, ast.Var]:
    """The variables a pattern binds when matched (slot values and tuple items), each
    with its first occurrence."""
    out: dict[str, ast.Var] = {}
    for slot in pattern.slots:
        v = slot.value
        if isinstance(v, ast.Var):
            out.setdefault(v.name, v)
        elif isinstance(v, ast.Tuple):
            for item in v.items:
                if isinstance(item, ast.Var):
                    out.setdefault(item.name, item)
    return out


def id_vars(value: ast.Value | None) -> list[str]:
    """The variables of an ^id value: ?r, or the variables of a tuple (?r ?o)."""
    if isinstance(value, ast.Var):
        return [value.name]
    if isinstance(value, ast.Tuple):
        return [i.name for i in value.items if isinstance(i, ast.Var)]
    return []


def condition_pattern(c: ast.Condition) -> ast.Pattern:
    return c.pattern if isinstance(c, ast.Not) else c


def positive(conditions: Iterable[ast.Condition]) -> Iterator[ast.Pattern]:
    """The conditions that bind: those not inside (not ...)."""
    for c in conditions:
        if isinstance(c, ast.Pattern):
            yield c


def subexpressions(expr: ast.Expr) -> Iterator[ast.Expr]:
    """Every sub-expression, outermost first, in reading order."""
    stack = [expr]
    while stack:
        e = stack.pop()
        yield e
        if isinstance(e, ast.Call):
            stack.extend(reversed(e.args))
        elif isinstance(e, ast.Cond):
            for clause in reversed(e.clauses):
                stack.append(clause.value)
                stack.append(clause.test)


def value_exprs(value: ast.Value) -> Iterator[ast.Expr]:
    """Every sub-expression of an attribute value (a tuple's items, or an expression)."""
    if isinstance(value, ast.Tuple):
        for item in value.items:
            yield from subexpressions(item)
    else:
        yield from subexpressions(value)


def free_vars(value: ast.Value) -> set[str]:
    """The variables an expression (or attribute value) uses."""
    return {e.name for e in value_exprs(value) if isinstance(e, ast.Var)}


def bound_by(form: ast.Concept | ast.Skill | ast.Process | ast.Motive) -> dict[str, str]:
    """Every variable the form binds -> its first binder (ELEMENTS, HEAD, TARGET,
    CONDITIONS or BINDS), in binding order."""
    out: dict[str, str] = {}

    def add(names: Iterable[str], by: str) -> None:
        for name in names:
            out.setdefault(name, by)

    for p in form.elements:
        add(pattern_vars(p), ELEMENTS)
    if isinstance(form, ast.Motive):
        add(pattern_vars(form.head), HEAD)
    if isinstance(form, ast.Skill) and form.target is not None:
        add(id_vars(condition_pattern(form.target).get("id")), TARGET)
    for p in positive(form.conditions):
        add(pattern_vars(p), CONDITIONS)
    for b in form.binds:
        add((b.var,), BINDS)
    return out
