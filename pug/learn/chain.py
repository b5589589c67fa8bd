"""Chains of processes, control -> rate -> level (beyond the paper: §7 "deeper lookahead").

A *level* is an attribute the target's core reads that only drift changes (processes no
control drives), by an increment g that reads a *rate* some control changes: a cart's
position moved by its velocity, a reservoir's level by a gate's opening. In one step a
control changes only the rate, so a one-step affordance cannot see the level move, and
a goal that must also stop there (parked at a mark, at rest) is lowered by every step
that gets the rate going. `settle` judges such a target at its *rest point*: where the
level comes to rest if, from the state at hand, the rate is brought to its rest value
R0 (where g vanishes: velocity 0; for clay that hardens above 500 degrees, 500) at a
constant deceleration a. With g taken at the braking's mean rate, the level moves

    L_rest = L + g(R) + (|R - R0| / a) * g'((R + R0) / 2)

where g' is g with its clips taken off (as the target's graded core is its veracity
unclipped, so that heating from cold shows progress), and every rate the core reads is
R0 there. The deceleration is half the strength the skill's control step would have
with the rate at rest here (§3.1: |b| x M x (1 - V), b the rate's gain per unit of
control, a gate on that gain taken open as far as the knowledge lets it): under
§3.1 the braking weakens in proportion to the remaining error, and a
constant deceleration reaches the same stopping point as one proportional to the
distance left when it is half the initial one (v^2 = 2 (c e / 2) e = c e^2). The
projection ignores the rate's own drift (friction helps braking). A level whose increment
reads the level itself linearly, with slope -1 <= s < 0 (a bulb's brightness following
its dimmer), needs no braking: held at any rate it comes to rest where its increment
vanishes, L_rest = L + g'/(-s), the rates as they are. The core at the rest
point becomes the function ``*T-rest``; the analysis then runs on it as on any core, so
an affordance > 0 promises that one executed step raises the target at its rest point
(docs/semantics.md, §4 "Chains"). Pure: returns a new `Target` and its retrieval.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pug import algebra
from pug.expr import FunctionLibrary, compile_expr
from pug.learn import analyse
from pug.learn.analyse import Analysis, Choice, gains, maximise
from pug.learn.retrieve import Retrieval, retrieve
from pug.learn.target import Target, lookahead, reads_of
from pug.memory import KnowledgeBase
from pug.scope import free_vars
from pug.syntax import ast

FLOOR = 0.01  # the least error signal 1 - V the projection brakes with (V = 1 would never stop)
NO_BRAKE = 1e-12  # the deceleration of a control whose gate is shut: no braking, no fault


@dataclass(frozen=True, slots=True)
class Chain:
    """A target judged at its rest point, its retrieval, and its rates' rest values."""

    target: Target
    retrieval: Retrieval
    rates: tuple[tuple[str, float], ...]  # each rate and its value at rest

    def graded(self, analysis: Analysis, choice: Choice) -> Choice:
        """The choice with ?umax the largest gain a full step of its control, either
        sign, makes *from rest* (every rate of the chain at rest) over the reachable
        range: the affordance is 1 when a step gains as much as the best start from rest
        (a brake's own step from rest only loses, so the control's best start sets the
        scale for both signs). Over the whole range the rest point's distance grows with
        the square of the rate, so the largest gain there is reached only at absurd
        speeds and would leave every real step a grade near 0."""
        control = choice.gains.control
        at_rest = dict(self.rates)
        box = {**analysis.box, **{r: (v, v) for r, v in self.rates if r in analysis.box}}
        best = 0.0
        for sign in (1.0, -1.0):
            g = gains(self.target, self.retrieval, control, sign)
            if g is not None:
                full = compile_expr(ast.Call("-", (g.full_next, g.now)), analysis.library)
                best = max(best, maximise(full, box, {**analysis.env, **at_rest}))
        return dataclasses.replace(choice, umax=float(f"{best:.6g}")) if best > 0.0 else choice


def settle(kb: KnowledgeBase, target: Target, retrieval: Retrieval, goal_text: str) -> Chain | None:
    """The target judged at its rest point, or None when it reads no level of a chain."""
    levels = _levels(target, retrieval)
    if not levels:
        return None
    ahead = lookahead(target, retrieval.elements, {v: [g] for v, g in levels.items()}, retrieval.taken)
    deeper = retrieve(kb, ahead, goal_text)  # what changes the rates the levels' drift reads
    library = FunctionLibrary(kb.functions)
    rates: dict[str, str] = {}  # level -> its rate
    graded: dict[str, ast.Expr] = {}  # level -> its increment unclipped
    at_rest: dict[str, ast.Expr] = {}  # rate -> its value at rest
    strength: list[ast.Expr] = []
    gates = _gate_spans(kb, library)
    lags: dict[str, ast.Expr] = {}  # level -> its rest point with the rates held
    for level, g in list(levels.items()):
        slope = _relaxation(_unclipped(g), level, library)
        if slope is not None:
            # the level relaxes toward a function of the rates: it comes to rest by
            # itself where its increment vanishes, the rates held as they are
            lags[level] = ast.Call("+", (ast.Var(level), ast.Call("/", (_unclipped(g), ast.Num(-slope)))))
            del levels[level]
    for level, g in levels.items():
        candidates = [r for r in sorted(free_vars(g) - {level}) if _gains(deeper, r)]
        if len(candidates) != 1:
            return None  # a drift reading several driven rates: beyond this projection
        rate = rates[level] = candidates[0]
        graded[level] = _unclipped(g)
        at_rest[rate] = ast.Num(_root(graded[level], rate, library))
        strength += [_opened(step, deeper, gates, library) for step in _gains(deeper, rate)]
    mapping: dict[str, ast.Expr] = {**at_rest, **lags}
    if levels:
        mapping.update(_braked(target, levels, rates, graded, at_rest, strength))
    core = algebra.fold(algebra.substitute(target.core, mapping))
    core, functions = _as_function(kb, target, core)
    rest = _with_core(target, core, deeper.elements, deeper.taken, functions)
    rest_rates = tuple(sorted((r, float(v.value)) for r, v in at_rest.items()))
    return Chain(rest, retrieve(kb, rest, goal_text), rest_rates)


def _braked(target, levels, rates, graded, at_rest, strength) -> dict[str, ast.Expr]:
    """Each integrating level -> where it stops when its rate is braked to rest at the
    constant deceleration the control's strength gives (the module's docstring)."""
    error = ast.Call("-", (ast.Num(1.0), algebra.substitute(target.veracity, at_rest)))
    decel = ast.Call(
        "*",
        (ast.Num(0.5), _max(strength), ast.Call("max", (ast.Num(FLOOR), error))),
    )
    if not all(isinstance(g, ast.Num) for g in strength):
        # a strength a shut gate with no known stop brings to 0 here: no braking, so
        # the rest point runs off as far as the floor lets it (at rest, nowhere)
        decel = ast.Call("max", (ast.Num(NO_BRAKE), decel))
    mapping: dict[str, ast.Expr] = {}
    for level, g in levels.items():
        r, r0 = ast.Var(rates[level]), at_rest[rates[level]]
        # how far the rate is from rest, and its mean while braking (R / 2 when R0 = 0)
        left = ast.Call("abs", (ast.Call("-", (r, r0)) if r0.value else r,))
        mean = ast.Call("*", (ast.Num(0.5), ast.Call("+", (r, r0)) if r0.value else r))
        half = algebra.substitute(graded[level], {r.name: mean})
        braking = ast.Call("/", (ast.Call("*", (left, half)), decel))
        mapping[level] = ast.Call("+", (ast.Var(level), g, braking))
    return mapping


def _levels(target: Target, retrieval: Retrieval) -> dict[str, ast.Expr]:
    """Variables the core reads that only drift changes, by an increment reading
    something else: variable -> summed increment."""
    out: dict[str, ast.Expr] = {}
    for var, _i, _attr in target.reads:
        changers = [(inst, d) for inst in retrieval.instances for v, d in inst.increments if v == var]
        if not changers or any(inst.controls for inst, _d in changers):
            continue
        g = algebra.fold(ast.Call("+", tuple(d for _inst, d in changers))) if len(changers) > 1 else changers[0][1]
        if free_vars(g) - {var}:
            out[var] = g
    return out


def _gains(retrieval: Retrieval, rate: str) -> list[ast.Expr]:
    """|b| x M for each control that changes `rate`: how much one full step of it moves
    the rate (the increment at S x M minus the increment at rest)."""
    out = []
    for inst in retrieval.instances:
        for var, delta in inst.increments:
            if var != rate:
                continue
            for cvar, control in inst.controls:
                if cvar not in free_vars(delta):
                    continue
                full = algebra.substitute(delta, {cvar: ast.Num(control.max)})
                rest = algebra.substitute(delta, {cvar: ast.Num(0.0)})
                step = algebra.fold(ast.Call("-", (full, rest)))
                out.append(ast.Num(abs(step.value)) if isinstance(step, ast.Num) else ast.Call("abs", (step,)))
    return out


def _gate_spans(kb: KnowledgeBase, library: FunctionLibrary) -> dict[tuple[str, str], tuple[float, float]]:
    """(type, attribute) -> the span from 0 to where its own increment stops it, for
    attributes some process moves toward a fixed stop (a clutch engaged up to 1)."""
    _changeable, _free, roots = analyse.changeable(kb, library)
    return {key: (min(0.0, *r), max(0.0, *r)) for key, r in roots.items() if r}


def _opened(step: ast.Expr, retrieval: Retrieval, gates, library: FunctionLibrary) -> ast.Expr:
    """A control's strength on a rate, |b| x M, with the gates it reads open as far as
    the knowledge lets them: the projection brakes with what the control can do, not
    with what a gate shut at this moment allows (a shut clutch would make braking
    impossible, the rest point infinitely far, and shutting it look like progress).
    Left as it is when it reads anything but such gates (a mass, a fixed setting)."""
    reads = {
        s.value.name: (p.type, s.attr) for p in retrieval.elements for s in p.slots if isinstance(s.value, ast.Var)
    }
    variables = free_vars(step)
    if not variables or any(reads.get(v) not in gates for v in variables):
        return step
    box = {v: gates[reads[v]] for v in variables}
    best = analyse.maximise(compile_expr(step, library), box, {v: hi for v, (_lo, hi) in box.items()})
    return ast.Num(float(f"{best:.6g}")) if best > 0.0 else step


def _unclipped(e: ast.Expr) -> ast.Expr:
    """An increment with its clips taken off, as a target's graded core is its veracity
    unclipped (pug/algebra.py): clay that hardens only above 500 degrees, ``(max 0 (/ (-
    ?c 500) 100))``, reads ``(/ (- ?c 500) 100)``, so heating from cold shows progress."""
    match e:
        case ast.Call(op="min" | "max" | "clamp"):
            core = algebra.graded_core(e)
            return _unclipped(core) if core != e else e
        case ast.Call(op=op, args=args):
            return ast.Call(op, tuple(_unclipped(a) for a in args))
    return e


def _root(g: ast.Expr, rate: str, library: FunctionLibrary) -> float:
    """The rate at which the level's unclipped increment vanishes, when it is linear in
    the rate alone (the cart stops at velocity 0, the clay at 500 degrees); else 0."""
    if free_vars(g) != {rate}:
        return 0.0
    fn = compile_expr(g, library)
    try:
        e0, e1, e2 = (float(fn({rate: x})) for x in (0.0, 1.0, 2.0))
    except (ArithmeticError, ValueError, TypeError):
        return 0.0
    if abs(e1 - e0) < 1e-12 or abs((e2 - e1) - (e1 - e0)) > 1e-9:
        return 0.0
    return -e0 / (e1 - e0) + 0.0  # + 0.0: no -0.0 in the learned file


def _relaxation(g: ast.Expr, level: str, library: FunctionLibrary) -> float | None:
    """The slope of the level's increment in the level itself, when the increment reads
    the level, is linear in it and the slope is a negative constant (a first-order lag:
    a bulb's brightness following its dimmer, ``(* 0.2 (- (* 100 ?l) ?x))``, slope
    -0.2); else None. Sampled at a few values of the other variables."""
    others = sorted(free_vars(g) - {level})
    if level not in free_vars(g) or not others:
        return None
    fn = compile_expr(g, library)
    slopes = set()
    for k, base in enumerate((0.0, 0.37, 1.9)):
        env = {v: base + 0.13 * i for i, v in enumerate(others)}
        try:
            e0, e1, e2 = (float(fn({**env, level: x})) for x in (0.0, 1.0, 2.0 + k))
        except (ArithmeticError, ValueError, TypeError):
            return None
        slope = e1 - e0
        if abs((e2 - e1) - (1.0 + k) * slope) > 1e-9 * max(1.0, abs(e2)):
            return None
        slopes.add(round(slope, 9))
    if len(slopes) != 1 or (slope := slopes.pop()) >= -1e-12 or slope <= -1.0 - 1e-12:
        return None  # a growth, a varying slope, or a step that overshoots its rest
    return slope


def _max(exprs: list[ast.Expr]) -> ast.Expr:
    return exprs[0] if len(exprs) == 1 else ast.Call("max", tuple(exprs))


def _as_function(kb: KnowledgeBase, target: Target, core: ast.Expr):
    """The rest-point core as a call of ``*T-rest`` over the variables it reads, so the
    affordance names it (its definition is learned with the skill)."""
    params = tuple(sorted(free_vars(core)))
    taken = set(kb.functions) | {f.name for f in target.functions}
    base = f"*{target.name}{'-not' if target.negated else ''}-rest"
    name, n = base, 2
    while name in taken and kb.functions.get(name) != ast.Function(name, params, core):
        name, n = f"{base}-{n}", n + 1
    fn = ast.Function(name, params, core)
    new = () if kb.functions.get(name) == fn else (fn,)
    return ast.Call(name, tuple(ast.Var(p) for p in params)), (*target.functions, *new)


def _with_core(target: Target, core: ast.Expr, elements, taken, functions=None) -> Target:
    """The target with `core` over the merged `elements`, one step deeper."""
    reads = reads_of(core, elements)
    return dataclasses.replace(
        target,
        core=core,
        elements=elements,
        reads=tuple((v, i, a) for v, (i, a) in sorted(reads.items())),
        taken=frozenset(taken),
        functions=functions if functions is not None else target.functions,
        ahead=target.ahead + 1,
    )
