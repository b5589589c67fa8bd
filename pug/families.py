"""Scenario families (pug sweep): draw concrete scenarios from a `family` form.

An instance is a function of the family and one integer seed only, so any instance
can be drawn again (and every sweep repeated) exactly. Draws are made in order with
(uniform lo hi), (integer lo hi) and (choice a b ...); any other expression is
evaluated with the language's own primitives. An instance that fails a :require test,
or whose entities cannot be kept :clearance apart, is drawn again. A goal may name a
draw (``(robot-at ^id (R1 ?t))`` with ``(?t (choice A B))``): the instance's goal holds
its drawn value, a constant as a scenario's goal must be.
"""

from __future__ import annotations

import math
import random
from collections.abc import Mapping

from pug.errors import PugError
from pug.expr import FunctionLibrary, evaluate
from pug.syntax import ast

MAX_ATTEMPTS = 1000  # draws of a whole instance before giving up
MAX_PLACEMENTS = 200  # draws of one repeated entity before drawing the instance again


class _Redraw(Exception):
    pass


class Sampler:
    def __init__(self, family: ast.Family, library: FunctionLibrary) -> None:
        self.family = family
        self.library = library

    def instance(self, seed: int) -> ast.Scenario:
        rng = random.Random(seed)
        for _ in range(MAX_ATTEMPTS):
            env: dict = {}
            try:
                entities = self._draw(rng, env)
            except _Redraw:
                continue
            f = self.family
            return ast.Scenario(
                name=f"{f.name}-{seed}",
                world=f.world,
                entities=tuple(entities),
                goals=tuple(_drawn_goal(g, env) for g in f.goals),
                max_cycles=f.max_cycles,
                threshold=f.threshold,
            )
        raise PugError(
            self.family.span,
            f"family {self.family.name}: no instance satisfies :require and "
            f":clearance after {MAX_ATTEMPTS} draws (seed {seed})",
        )

    def _draw(self, rng: random.Random, env: dict) -> list[ast.Pattern]:
        for b in self.family.draws:
            env[b.var] = self._eval(b.expr, env, rng)
        for test in self.family.require:
            if not self._eval(test, env, rng):
                raise _Redraw
        placed = [self._entity(p, env, rng, "") for p in self.family.entities]
        if not self._apart(placed):
            raise _Redraw
        for rep in self.family.repeats:
            count = int(self._eval(rep.count, env, rng))
            for i in range(1, count + 1):
                for _ in range(MAX_PLACEMENTS):
                    inner = {**env, "i": i}
                    for b in rep.draws:
                        inner[b.var] = self._eval(b.expr, inner, rng)
                    entity = self._entity(rep.entity, inner, rng, str(i))
                    if self._apart([*placed, entity]):
                        placed.append(entity)
                        break
                else:
                    raise _Redraw
        return placed

    def _entity(self, pattern: ast.Pattern, env: Mapping, rng: random.Random, suffix: str) -> ast.Pattern:
        slots = []
        for slot in pattern.slots:
            value = self._eval(slot.value, env, rng)
            if slot.attr == "id" and suffix:
                value = f"{value}{suffix}"
            slots.append(ast.Slot(slot.attr, _constant(value)))
        return ast.Pattern(pattern.type, tuple(slots))

    def _apart(self, entities: list[ast.Pattern]) -> bool:
        """Every two entities with ^x ^y ^radius at least :clearance apart (surfaces)."""
        gap = self.family.clearance
        if gap is None:
            return True
        circles = []
        for e in entities:
            x, y, r = (e.get(a) for a in ("x", "y", "radius"))
            if all(isinstance(v, ast.Num) for v in (x, y, r)):
                circles.append((x.value, y.value, r.value))
        for k, (x1, y1, r1) in enumerate(circles):
            for x2, y2, r2 in circles[k + 1 :]:
                if math.hypot(x1 - x2, y1 - y2) - r1 - r2 < gap:
                    return False
        return True

    def _eval(self, e: ast.Expr, env: Mapping, rng: random.Random) -> object:
        match e:
            case ast.Call(op="uniform", args=(lo, hi)):
                return rng.uniform(float(self._eval(lo, env, rng)), float(self._eval(hi, env, rng)))
            case ast.Call(op="integer", args=(lo, hi)):
                return rng.randint(int(self._eval(lo, env, rng)), int(self._eval(hi, env, rng)))
            case ast.Call(op="choice", args=args):
                return self._eval(args[rng.randrange(len(args))], env, rng)
            case ast.Call(op=op, args=args) if _random_inside(e):
                values = [self._eval(a, env, rng) for a in args]
                return evaluate(ast.Call(op, tuple(_constant(v) for v in values), e.span), {}, self.library)
            case ast.Cond(clauses=clauses) if _random_inside(e):
                for c in clauses:
                    if self._eval(c.test, env, rng):
                        return self._eval(c.value, env, rng)
                raise PugError(e.span, "no cond clause applies")
        return evaluate(e, env, self.library)


def _drawn_goal(goal: ast.Condition, env: Mapping) -> ast.Condition:
    """A family goal with every draw it names replaced by the drawn value."""
    if isinstance(goal, ast.Not):
        return ast.Not(_drawn_goal(goal.pattern, env), goal.span)

    def value(v: ast.Value) -> ast.Value:
        if isinstance(v, ast.Tuple):
            return ast.Tuple(tuple(value(i) for i in v.items), v.span)
        return _constant(env[v.name]) if isinstance(v, ast.Var) else v

    return ast.Pattern(goal.type, tuple(ast.Slot(s.attr, value(s.value), s.span) for s in goal.slots), goal.span)


def _random_inside(e: ast.Expr) -> bool:
    match e:
        case ast.Call(op=op, args=args):
            return op in ("uniform", "integer", "choice") or any(_random_inside(a) for a in args)
        case ast.Cond(clauses=cs):
            return any(_random_inside(c.test) or _random_inside(c.value) for c in cs)
    return False


def _constant(value: object) -> ast.Expr:
    if isinstance(value, bool):
        return ast.Sym("t") if value else ast.Num(0)
    if isinstance(value, int):
        return ast.Num(value)
    if isinstance(value, float):
        return ast.Num(round(value, 6))  # readable replay files; the instance is this rounded one
    return ast.Sym(str(value))
