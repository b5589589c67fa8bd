"""Chains of processes, control -> rate -> ... -> level (beyond the paper: §7 "deeper lookahead").

A *level* is an attribute the target's core reads that only drift changes, by an
increment g reading a *rate*; that rate is driven by a control (a cart's velocity by a
force) or, deeper, only by drift reading another rate, down to one a control drives
(height <- speed <- acceleration <- winch). In one step a control changes only the
innermost rate, so a one-step affordance cannot see the level move. `settle` judges
such a target at its *rest point*: where the level stops if, from the state at hand,
the rates are brought to rest one by one, the driven one first, each while the ones
above it are at rest before and after (its rest value R0: where the increment reading
it vanishes; velocity 0; for clay that hardens above 500 degrees, 500):

* the driven rate ramps to R0 at a constant deceleration a: |R - R0| / a steps;
* a rate below it is moved by a symmetric swing of the one above (a triangle, an
  S-curve ...): with the increment linear in the rate above, slope c, moving it by D
  takes T(D) = 2 T'(P) steps where D = |c| P T'(P), T' the time of the rate above;
  T(D) = alpha D^beta with beta = 1, 1/2, 1/3 ... down the chain;
* over each phase every variable below moves by the phase's time x its increment at
  the mean of the variable above (exact for a linear increment and a symmetric swing).

For control -> rate -> level this is L_rest = L + g(R) + (|R - R0| / a) x g'((R +
R0) / 2), g' being g with its clips taken off (as the target's graded core is its
veracity unclipped, so that heating from cold shows progress). The deceleration is
SHARE (1/4) of the strength the skill's control step would have with the rates at rest
here (§3.1: |b| x M x (1 - V), b the rate's gain per unit of control, a gate on that
gain taken open as far as the knowledge lets it). Under §3.1 the braking weakens in
proportion to the remaining error; a constant deceleration of half the initial one
would stop exactly where that braking does, but then a braking step at full strength
only holds the rest point where it is (its rate of change is v (2 - 1 / share)), so
coasting and rounding push it past the mark; at a quarter a braking step pulls it back.
A driven rate's own drag (``(* -0.1 ?s)``, slope -k) brakes too: the ramp's
deceleration is a + k |R - R0| / 2, exact for braking alone and for drag alone. A
constant force on it (gravity's -0.01 on a car's speed: the world's increment on the
rate at its rest, controls at 0) adds its component toward the rest, so it brakes a
car running up and hinders one sliding back (where it beats the braking, the rate never
rests); at the rest the chain is taken held there by a control balancing it. A
level whose increment reads the level itself linearly, with slope -1 <= s < 0 (a
bulb's brightness following its dimmer), needs no braking: held at any rate it comes
to rest where its increment vanishes, L_rest = L + g'/(-s), the rates as they are.
A phase whose rate already moves the one above toward its rest (a falling cage's
acceleration up) is run backward, as part of the swing that stops the one above; one
whose rate would carry the one above past its rest ends where that one first rests. A
conjunct of the target that reads a rate and no level reads it as it is, and a level
that decays in proportion to itself decays by its factor to the power of the time.
The core at the rest point becomes the function ``*T-rest``; the analysis then runs
on it as on any core, so an affordance > 0 promises that one executed step raises the
target at its rest point (docs/semantics.md, §4 "Chains"). A target that already
reads a rest point (a chain skill's affordance, served by a gate's skill) is not
projected again. Pure: returns a new `Target` and its retrieval.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pug import algebra
from pug.expr import FunctionLibrary, compile_expr
from pug.learn import analyse
from pug.learn.analyse import Analysis, Choice, gains, maximise
from pug.learn.retrieve import Retrieval, retrieve
from pug.learn.target import Target, lookahead, reads_of, reads_rest_point
from pug.memory import KnowledgeBase
from pug.scope import free_vars
from pug.syntax import ast

FLOOR = 0.01  # the least error signal 1 - V the projection brakes with (V = 1 would never stop)
# the share of the control's strength the projection brakes with: below 1/2, so that
# braking at full strength moves the rest point back (module docstring)
SHARE = 0.25
LEAST_FACTOR = 1e-9  # the least factor a step of a proportional level keeps (expt of 0 faults for a negative time)
NO_BRAKE = 1e-12  # the deceleration of a control whose gate is shut: no braking, no fault


@dataclass(frozen=True, slots=True)
class Chain:
    """A target judged at its rest point, its retrieval, and its rates' rest values."""

    target: Target
    retrieval: Retrieval
    rates: tuple[tuple[str, float], ...]  # each rate and its value at rest
    # several chains in one target whose core is a sum over them (a drone's two axes):
    # each chain's own part of the core at rest, its controls judged on that part alone
    parts: tuple[Chain, ...] = ()
    several: bool = False  # the target reads the levels of several chains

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


MAX_DEPTH = 4  # rates between a level and the control that drives the last of them


def settle(kb: KnowledgeBase, target: Target, retrieval: Retrieval, goal_text: str) -> Chain | None:
    """The target judged at its rest point, or None when it reads no level of a chain."""
    levels = _levels(target, retrieval)
    if not levels or _at_horizon(kb, target):
        return None
    library = FunctionLibrary(kb.functions)
    lags: dict[str, ast.Expr] = {}  # level -> its rest point with the rates held
    for level, g in list(levels.items()):
        slope = _relaxation(algebra.unclipped(g), level, library)
        if slope is not None:
            # the level relaxes toward a function of the rates: it comes to rest by
            # itself where its increment vanishes, the rates held as they are
            lags[level] = ast.Call("+", (ast.Var(level), ast.Call("/", (algebra.unclipped(g), ast.Num(-slope)))))
            del levels[level]
    # follow each level's drift down, rate by rate, to a rate some control drives
    chains = {level: [level] for level in levels}
    increments = dict(levels)  # every variable of a chain but the driven rate -> its increment
    ahead, deeper, open_ = target, retrieval, dict(levels)
    strength: dict[str, list[ast.Expr]] = {}  # driven rate -> each control's full step on it
    friction: dict[str, float] = {}  # driven rate -> the share of it its own drift takes off a step
    push: dict[str, float] = {}  # driven rate -> the world's own increment on it at its rest, controls at 0
    gates = _gate_spans(kb, library)
    for _depth in range(MAX_DEPTH):
        ahead = lookahead(ahead, deeper.elements, {v: [g] for v, g in open_.items()}, deeper.taken)
        deeper = retrieve(kb, ahead, goal_text)  # what changes the rates the drift reads
        open_ = {}
        for path in chains.values():
            if path[-1] not in increments:
                continue  # ends at a driven rate
            candidates = [r for r in sorted(free_vars(increments[path[-1]]) - {path[-1]}) if _changed(deeper, r)]
            if len(candidates) != 1 or candidates[0] in path:
                return None  # a drift reading several changed rates: beyond this projection
            rate = candidates[0]
            path.append(rate)
            if _gains(deeper, rate):
                rest = _root(algebra.unclipped(increments[path[-2]]), rate, library)
                friction[rate] = _friction(deeper, rate, rest, library)
                push[rate] = _push(deeper, rate, rest, library)
                for step in _gains(deeper, rate):
                    opened = _opened(step, deeper, gates, library)
                    if opened not in strength.setdefault(rate, []):
                        strength[rate].append(opened)
            else:
                drift = _drift(deeper, rate)
                if drift is None:
                    return None
                increments[rate] = open_[rate] = drift
        if not open_:
            break
    else:
        return None  # deeper than MAX_DEPTH
    # a level that is a rate of another level's chain (a speed the height reads too)
    # comes to rest with that chain
    inner = {rate for path in chains.values() for rate in path[1:]}
    chains = {level: path for level, path in chains.items() if level not in inner}
    lags = {level: rest for level, rest in lags.items() if level not in inner}
    at_rest: dict[str, ast.Expr] = {}  # each rate -> its value at rest
    for path in chains.values():
        for upper, rate in zip(path, path[1:], strict=False):
            at_rest[rate] = ast.Num(_root(algebra.unclipped(increments[upper]), rate, library))
    mapping: dict[str, ast.Expr] = {**at_rest, **lags}
    if chains:
        projected = _braked(target, chains, increments, at_rest, strength, friction, push, library)
        if projected is None:
            return None
        mapping.update(projected)
    core = _judged(target, mapping, set(at_rest), set(chains) | set(lags), library)
    core, functions = _as_function(kb, target, core)
    rest = _with_core(target, core, deeper.elements, deeper.taken, functions)
    rest_rates = tuple(sorted((r, float(v.value)) for r, v in at_rest.items()))
    parts = []
    for level, own in (_split(target, chains, library) or {}).items() if not lags else ():
        attr = next(a for v, _i, a in target.reads if v == level)
        part, part_functions = _as_function(kb, target, algebra.fold(algebra.substitute(own, mapping)), attr)
        part_target = _with_core(target, part, deeper.elements, deeper.taken, part_functions)
        parts.append(Chain(part_target, retrieve(kb, part_target, goal_text), rest_rates))
    return Chain(rest, retrieve(kb, rest, goal_text), rest_rates, tuple(parts), len(chains) > 1)


def _judged(target: Target, mapping: dict[str, ast.Expr], rates: set[str], levels: set[str], library) -> ast.Expr:
    """The target's core at the rest point. A conjunct of it (an argument of its
    minimum, an AND) that reads a rate and no level grades the rate for its own sake
    (a dryer's drum not so hot that it scorches the laundry it dries): bringing the
    rate to rest is how the level is judged, not what that conjunct asks, so there the
    rate is read as it is. Judged at rest it would always hold (the drum at rest is
    cold) and heating past the band would look harmless."""
    body = _inlined(target.core, target, library)
    if isinstance(body, ast.Call) and body.op == "min":
        own = [free_vars(a) & rates and not free_vars(a) & levels for a in body.args]
        if any(own):
            held = {v: e for v, e in mapping.items() if v not in rates}
            args = tuple(algebra.substitute(a, held if o else mapping) for a, o in zip(body.args, own, strict=True))
            return algebra.fold(ast.Call("min", args))
    return algebra.fold(algebra.substitute(target.core, mapping))


def _inlined(core: ast.Expr, target: Target, library) -> ast.Expr:
    """The core with a call of the target's own graded function replaced by its body."""
    own = {f.name: f for f in target.functions}
    if isinstance(core, ast.Call) and core.op in own:
        fn = own[core.op]
        return algebra.substitute(fn.body, dict(zip(fn.params, core.args, strict=True)))
    return core


def _at_horizon(kb: KnowledgeBase, target: Target) -> bool:
    """Whether the target already judges a chain at its rest point: a chain skill's
    affordance, which a supporting skill (a gear that gates the motor) serves one step
    on; projected again, coasting would look like it changes what the motor affords."""
    return reads_rest_point(kb, target.concept)


def _braked(target, chains, increments, at_rest, strength, friction, push, library) -> dict[str, ast.Expr] | None:
    """Each level -> where it stops when the rates of its chain are brought to rest one
    by one, the one the control drives first (the module's docstring)."""
    errors = _errors(target, chains, at_rest, library)
    proportional = {v for path in chains.values() for v in path[:-1] if _proportional(increments[v], v, library)}
    mapping: dict[str, ast.Expr] = {}
    for level, path in chains.items():
        steps = strength[path[-1]]
        decel = ast.Call(
            "*",
            (ast.Num(SHARE), _max(steps), ast.Call("max", (ast.Num(FLOOR), errors[level]))),
        )
        if not all(isinstance(g, ast.Num) for g in steps):
            # a strength a shut gate with no known stop brings to 0 here: no braking, so
            # the rest point runs off as far as the floor lets it (at rest, nowhere)
            decel = ast.Call("max", (ast.Num(NO_BRAKE), decel))
        state: dict[str, ast.Expr] = {v: ast.Var(v) for v in path}
        # one step as things are, then the rates brought to rest, the driven one first
        state.update({v: ast.Call("+", (ast.Var(v), increments[v])) for v in path[:-1]})
        # time(delta): steps to move the j-th rate by delta and leave every rate above
        # it at rest; the driven rate ramps at the deceleration, each one below it by
        # a symmetric swing of the one above (a triangle, an S-curve, ...)
        alpha, beta = ast.Call("/", (ast.Num(1.0), decel)), 1.0
        times: dict[str, tuple[ast.Expr, float]] = {path[-1]: (alpha, beta)}
        for upper, rate in reversed(list(zip(path[1:], path[2:], strict=False))):
            slope = _slope(increments[upper], rate, library)
            if slope is None:
                return None  # a middle link that is not linear in the rate it reads
            # delta = |slope| x peak x time(peak): peak = (delta / (|slope| alpha))^(1 / (1 + beta))
            alpha = ast.Call(
                "*",
                (
                    ast.Num(2.0),
                    alpha,
                    ast.Call("expt", (ast.Call("*", (ast.Num(abs(slope)), alpha)), ast.Num(-beta / (1.0 + beta)))),
                ),
            )
            beta = beta / (1.0 + beta)
            times[upper] = (alpha, beta)
        for j in range(len(path) - 1, 0, -1):
            rate, r0 = path[j], at_rest[path[j]]
            start = state[rate]
            left = ast.Call("abs", (ast.Call("-", (start, r0)) if r0.value else start,))
            a, b = times[rate]
            if friction.get(rate) or push.get(rate):
                # the driven rate's own drag brakes too: at the phase's mean rate, so
                # exact both for braking alone and for drag alone (coasting to rest)
                brake = decel
                if friction.get(rate):
                    brake = ast.Call("+", (decel, ast.Call("*", (ast.Num(0.5 * friction[rate]), left))))
                if push.get(rate):
                    # a constant force on the rate (gravity on a car's speed) brakes a
                    # rate moving against it and hinders one moving with it; where it
                    # beats the braking the rate never comes to rest (module docstring)
                    along = ast.Cond(
                        (
                            ast.CondClause(ast.Call(">", (start, r0)), ast.Num(-push[rate])),
                            ast.CondClause(ast.Sym("t"), ast.Num(push[rate])),
                        )
                    )
                    brake = ast.Call("max", (ast.Num(NO_BRAKE), ast.Call("+", (brake, along))))
                time = ast.Call("/", (left, brake))
            elif b == 1.0:
                time = ast.Call("*", (a, left))
            else:
                time = ast.Call("*", (a, ast.Call("expt", (left, ast.Num(b)))))
            # every variable below moves at its increment, read at the mean of the one
            # above over this phase (exact for a linear increment and a symmetric swing)
            end = r0
            if j >= 2:
                time, end = _signed(
                    time, state[path[j - 1]], at_rest[path[j - 1]], increments[path[j - 1]], rate, start, r0
                )
            old, new = start, end
            moved: dict[str, ast.Expr] = {rate: end}
            for i in range(j - 1, -1, -1):
                below = path[i]
                mean = ast.Call("*", (ast.Num(0.5), ast.Call("+", (old, new)) if new != ast.Num(0.0) else old))
                at_mean = {**state, path[i + 1]: mean}
                if below in proportional:
                    # drying in proportion to the damp left: the level decays by a
                    # factor a step, so over the phase by that factor to the time
                    s = algebra.substitute(algebra.unclipped(increments[below]), {**at_mean, below: ast.Num(1.0)})
                    factor = ast.Call("max", (ast.Num(LEAST_FACTOR), ast.Call("+", (ast.Num(1.0), s))))
                    old, new = state[below], ast.Call("*", (state[below], ast.Call("expt", (factor, time))))
                else:
                    g = algebra.substitute(algebra.unclipped(increments[below]), at_mean)
                    old, new = state[below], ast.Call("+", (state[below], ast.Call("*", (time, g))))
                moved[below] = new
            state.update(moved)
        mapping[level] = state[level]
    return mapping


def _errors(target: Target, chains, at_rest, library: FunctionLibrary) -> dict[str, ast.Expr]:
    """Each level -> the error signal 1 - V its chain brakes with, the rates at rest.
    With one chain, the target's: §3.1's (1 - V) of the step the skill executes. With
    several (a drone's two axes), each chain brakes with its own contribution to the
    target, so that one axis's rest point never reads the other axis: where the
    graded core is a sum whose every term reads the variables of at most one chain
    (``1 - |a - x| / 4 - |b - y| / 4 - ...``), chain k's error is 1 minus the core
    clipped to [0, 1] with the terms of the other chains left out (as if they were
    done). Braking with the shared error, each axis's affordance read the other's
    distance, and the learner added supports across the axes (north for east). A core
    with a term that reads two chains keeps the shared error."""
    split = _split(target, chains, library)
    if split is None:
        shared = ast.Call("-", (ast.Num(1.0), algebra.substitute(target.veracity, at_rest)))
        return dict.fromkeys(chains, shared)
    return {
        level: ast.Call("-", (ast.Num(1.0), algebra.clip01(algebra.fold(algebra.substitute(own, at_rest)))))
        for level, own in split.items()
    }


def _split(target: Target, chains, library: FunctionLibrary) -> dict[str, ast.Expr] | None:
    """Each level -> its chain's own part of the target's graded core: the terms of the
    core read as a sum (`algebra.terms`) that read that chain's variables, with those
    that read no chain's (the constant): the core as if every other chain were done.
    None for one chain, or when a term reads the variables of two."""
    if len(chains) < 2:
        return None
    functions = {**library.forms, **{f.name: f for f in target.functions}}
    parts = algebra.terms(target.core, functions)
    if parts is None:
        return None
    members = {level: set(path) for level, path in chains.items()}
    owners = [{level for level, names in members.items() if free_vars(t) & names} for _c, t in parts]
    if any(len(o) > 1 for o in owners):
        return None
    return {
        level: algebra.fold(
            ast.Call(
                "+",
                tuple(
                    ast.Call("*", (ast.Num(c), t))
                    for (c, t), o in zip(parts, owners, strict=True)
                    if level in o or not o
                ),
            )
        )
        for level in chains
    }


def _signed(time, upper, u0, increment, rate, start, r0) -> tuple[ast.Expr, ast.Expr]:
    """The phase's time and the rate's value at its end. Negative when the rate already
    moves the one above toward its rest and bringing the rate to rest would not carry
    that one past it (a cage braking its fall with the acceleration up): the rate is
    then part of the swing that stops the one above, and the phase is run backward to
    where that swing began, so that more of the braking rate moves the rest point the
    braking way. Run forward, the time spent bringing the rate to 0 at the speed as it
    is counted against it, and the rest point moved away (hover's cage drifted past its
    floor). At the rate's rest and where bringing it to rest lands the rate above
    exactly at its own, both ways agree, so the projection stays continuous.

    Where bringing the rate to rest would carry the one above past its rest (braking
    harder than it takes), the phase ends where the one above first comes to rest, the
    rate part-way to its own: there the level stops, and the agent acts again. Run to
    the end, the rate above reversed, and at the projection's cautious deceleration
    (far below the step executed near the goal) a cage still braking gently looked
    bound to fall back, so the winch eased off and the cage passed its floor by 0.4."""
    mean = ast.Call("*", (ast.Num(0.5), ast.Call("+", (start, r0)) if r0 != ast.Num(0.0) else start))
    delta = ast.Call("*", (time, algebra.substitute(algebra.unclipped(increment), {rate: mean})))
    error = ast.Call("-", (u0, upper)) if u0 != ast.Num(0.0) else ast.Call("-", (upper,))
    toward = ast.Call("*", (error, delta))
    square = ast.Call("*", (error, error))
    back = ast.Call("and", (ast.Call(">", (toward, ast.Num(0.0))), ast.Call("<=", (toward, square))))
    over = ast.Call(">", (toward, square))
    # braking harder than it takes: the share of the phase until the rate above first
    # rests, 1 - sqrt(1 - e^2 / toward) (the root of its quadratic travel, 1 where it
    # lands exactly at rest, so continuous with the forward reading)
    rests = ast.Call("-", (ast.Num(1.0), ast.Call("/", (square, toward))))
    first = ast.Call("-", (ast.Num(1.0), ast.Call("sqrt", (ast.Call("max", (ast.Num(0.0), rests)),))))
    share = ast.Cond(
        (ast.CondClause(back, ast.Num(-1.0)), ast.CondClause(over, first), ast.CondClause(ast.Sym("t"), ast.Num(1.0)))
    )
    end = ast.Call("+", (start, ast.Call("*", (ast.Call("-", (r0, start)), ast.Call("abs", (share,))))))
    return ast.Call("*", (share, time)), end


def _proportional(g: ast.Expr, var: str, library: FunctionLibrary) -> bool:
    """Whether the increment is the variable times a factor that varies with the rest
    (laundry drying by (* -0.02 ?m (/ (- ?c 20) 10))): linear in it with no intercept
    and no constant slope. Moved by the time x its increment, such a level would fall
    past 0 over a long phase (the damp below dry)."""
    found = analyse.linear_in(algebra.unclipped(g), var, library)
    return found is not None and found.slope is None and found.root == 0.0


def _changed(retrieval: Retrieval, var: str) -> bool:
    return any(v == var for inst in retrieval.instances for v, _d in inst.increments)


def _friction(retrieval: Retrieval, rate: str, rest: float, library: FunctionLibrary) -> float:
    """k when the rate's own drift takes k x its distance from its rest value off each
    step, 0 < k <= 1 (a drum's drag, ``(* -0.1 ?s)``; a drum cooling toward the room,
    ``(* -0.02 (- ?c 20))``, that dries nothing at 20); else 0 (no drift, one that
    pushes it, or one that settles it elsewhere)."""
    drift = [d for inst in retrieval.instances if not inst.controls for v, d in inst.increments if v == rate]
    if not drift:
        return 0.0
    found = analyse.linear_in(algebra.unclipped(ast.Call("+", tuple(drift))), rate, library)
    if found is None or found.slope is None or found.root != rest or not -1.0 <= found.slope < 0.0:
        return 0.0
    return -found.slope


def _push(retrieval: Retrieval, rate: str, rest: float, library: FunctionLibrary) -> float:
    """The world's own increment on a driven rate at its rest value, every control at 0
    (gravity's ``-0.01`` on a funicular's speed): what the rate does where the chain
    would rest unless a control holds it. 0 where that is no constant (it reads
    something but the rate) or vanishes (a drag toward the rest, `_friction`)."""
    terms = []
    for inst in retrieval.instances:
        zero = {cvar: ast.Num(0.0) for cvar, _c in inst.controls}
        terms += [algebra.substitute(d, {**zero, rate: ast.Num(rest)}) for v, d in inst.increments if v == rate]
    if not terms:
        return 0.0
    found = algebra.fold(ast.Call("+", tuple(terms)) if len(terms) > 1 else terms[0])
    return float(found.value) if isinstance(found, ast.Num) and abs(found.value) > FLOOR * FLOOR else 0.0


def _drift(retrieval: Retrieval, var: str) -> ast.Expr | None:
    """The summed increment of `var` when only drift changes it, else None."""
    changers = [(inst, d) for inst in retrieval.instances for v, d in inst.increments if v == var]
    if not changers or any(inst.controls for inst, _d in changers):
        return None
    return algebra.fold(ast.Call("+", tuple(d for _inst, d in changers))) if len(changers) > 1 else changers[0][1]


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


def _root(g: ast.Expr, rate: str, library: FunctionLibrary) -> float:
    """The rate at which the level's unclipped increment vanishes, when it is linear in
    the rate with a root common to every value of what else it reads (the cart stops at
    velocity 0, the clay at 500 degrees, laundry drying by (* -0.02 ?m (- ?c 20)) at 20
    whatever its damp); else 0."""
    found = analyse.linear_in(g, rate, library)
    return found.root if found is not None and found.root is not None else 0.0


def _slope(g: ast.Expr, rate: str, library: FunctionLibrary) -> float | None:
    """The constant slope of an increment in the rate it reads (a speed's increment
    ``?a`` in the acceleration: 1), or None when it is not linear with one."""
    found = analyse.linear_in(algebra.unclipped(g), rate, library)
    return None if found is None else found.slope


def _relaxation(g: ast.Expr, level: str, library: FunctionLibrary) -> float | None:
    """The slope of the level's increment in the level itself, when the increment reads
    the level and something else, is linear in the level and the slope is a negative
    constant, -1 <= s < 0 (a first-order lag: a bulb's brightness following its
    dimmer, ``(* 0.2 (- (* 100 ?l) ?x))``, slope -0.2); else None."""
    if level not in free_vars(g) or not free_vars(g) - {level}:
        return None
    found = analyse.linear_in(g, level, library)
    if found is None or found.slope is None or not -1.0 - 1e-12 < found.slope < -1e-12:
        return None  # a growth, a varying slope, or a step that overshoots its rest
    return found.slope


def _max(exprs: list[ast.Expr]) -> ast.Expr:
    return exprs[0] if len(exprs) == 1 else ast.Call("max", tuple(exprs))


def _as_function(kb: KnowledgeBase, target: Target, core: ast.Expr, part: str = ""):
    """The rest-point core as a call of ``*T-rest`` over the variables it reads, so the
    affordance names it (its definition is learned with the skill); one chain's own
    part of it as ``*T-ATTR-rest``, ATTR its level's attribute."""
    params = tuple(sorted(free_vars(core)))
    taken = set(kb.functions) | {f.name for f in target.functions}
    base = f"*{target.name}{'-not' if target.negated else ''}{'-' + part if part else ''}-rest"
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
