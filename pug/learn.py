"""Analytical learning of qualitative skills and affordance concepts (paper §4).

Invoked by the planners at a retrieval failure for a goal G on concept T (maybe
negated). Following §4.2 and §4.3, step by step:

 1. generalise G into the new skill's head and :target (T's ^id variables);
 2. read T's :veracity through its :binds and take its graded core (pug.algebra);
 3. find the attributes {A} the core depends on;
 4. retrieve the processes {P} whose :changes touch {A}, unifying each process's
    entities with T's elements (same ^id, or the only element of that type);
 5. collect the state and control attributes {B} of {P}: they become the elements;
 6. for each control attribute C of {P} (one skill per control, so each affordance
    judges one control; the motion planner combines them) pick the sign S whose
    full-effect step raises T's core the most over the current state and the probe
    states (so move-to is forward even when the target is behind, as in §3.3's 120
    degree example); where both signs do equally well somewhere, the one that helps
    in the current state — so the same goal gives a right or a left turn depending
    on where the object is (§4.4);
 7. build the affordance concept: substitute the summed increments (C = S x M, other
    controls 0: the skill "in isolation") into the core, giving ?next; its veracity is
    0 when ?u = ?next - ?now <= 0, 1 when ?u reaches its largest value ?umax, and
    ?u / ?umax between (§4.3). ?umax is estimated over the current state and probe
    states (each changeable input set to 0 in turn), which is exact for the paper's
    move skill (docs/semantics.md).

Names follow one scheme: the skill is STEM-plus|minus-to-TARGET (STEM is the control
attribute without "-rate"; TARGET gets "not-" when negated) and its affordance is
affords-SKILL. The same (target, control, sign) is never learned twice.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from pug import algebra
from pug.beliefs import BeliefState, CPattern, match_elements
from pug.errors import PugError, Span
from pug.expr import FunctionLibrary, compile_expr, free_vars
from pug.memory import KnowledgeBase
from pug.state import Goal
from pug.syntax import ast
from pug.syntax.printer import print_form

EPS = 1e-9
SAME_BEST = 0.01  # best cases this close (relatively) count as equal: probes are coarse
RETRY_AFTER = 20  # cycles before retrying a goal that could not be learned


@dataclass
class _Element:
    """One element of the merged concept: a type and attribute -> value slots."""

    type: str
    slots: dict[str, ast.Value]

    def id_var(self) -> str | None:
        v = self.slots.get("id")
        return v.name if isinstance(v, ast.Var) else None

    def pattern(self, only_ids: bool = False) -> ast.Pattern:
        items = []
        for attr, value in self.slots.items():
            if only_ids and attr != "id" and not isinstance(value, (ast.Sym, ast.Num, ast.Str)):
                continue
            items.append(ast.Slot(attr, value))
        return ast.Pattern(self.type, tuple(items))


@dataclass
class _ProcessInstance:
    process: ast.Process
    increments: dict[str, ast.Expr]  # T variable -> increment (controls still symbolic)
    controls: dict[str, tuple[str, str, str]]  # control variable -> (entity type, attr, entity var)
    conditions: list[ast.Condition]


@dataclass
class _Control:
    entity_type: str
    attr: str
    entity_var: str
    max: float


class LearningFailure(Exception):
    pass


class Learner:
    def __init__(self, kb: KnowledgeBase, *, scenario: str = "", reporter=None, trace=None) -> None:
        self.kb = kb
        self.scenario = scenario
        self.reporter = reporter
        self.trace = trace
        self.failures: list[str] = []
        self._failed: dict[tuple, int] = {}
        self.keys: dict[tuple, str] = {}
        for skill in kb.skills.values():
            key = skill_key(skill)
            if key is not None:
                self.keys.setdefault(key, skill.name)

    # ------------------------------------------------------------ entry point
    def learn(self, goal: Goal, state: BeliefState, exclude: frozenset, where: str, cycle: int) -> bool:
        """Try to learn skills (and affordance concepts) for goal; True if any added."""
        attempt = (goal, exclude)
        if attempt in self._failed and cycle - self._failed[attempt] < RETRY_AFTER:
            return False
        try:
            forms = self.acquire(goal, state, exclude)
        except LearningFailure as exc:
            self._failed[attempt] = cycle
            message = str(exc)
            if message not in self.failures:
                self.failures.append(message)
                if self.trace:
                    self.trace.emit("learning-failure", cycle=cycle, goal=goal.text(), where=where, message=message)
                if self.reporter:
                    self.reporter.learning_failed(cycle, message)
            return False
        if not forms:
            self._failed[attempt] = cycle
            return False
        for skill, concept in forms:
            provenance = f"learned by pug: scenario {self.scenario or '?'}, cycle {cycle}, goal {goal.text()} ({where})"
            skill = _with_comment(skill, provenance)
            concept = _with_comment(concept, provenance)
            self.kb.learn(concept)
            self.kb.learn(skill)
            for kind, form in (("concept", concept), ("skill", skill)):
                if self.trace:
                    self.trace.emit(
                        "learned",
                        cycle=cycle,
                        kind=kind,
                        name=form.name,
                        goal=goal.text(),
                        where=where,
                        source=print_form(form),
                    )
                if self.reporter:
                    self.reporter.learned(cycle, kind, form.name, goal, where)
        return True

    # ------------------------------------------------------------ §4.2 / §4.3
    def acquire(self, goal: Goal, state: BeliefState, exclude: frozenset) -> list[tuple[ast.Skill, ast.Concept]]:
        target = self.kb.concepts.get(goal.predicate)
        if target is None:
            raise LearningFailure(f"{goal.text()}: no concept defines '{goal.predicate}'")
        if target.veracity is None:
            raise LearningFailure(f"{goal.text()}: concept '{target.name}' has no :veracity to analyse")
        head_ids = algebra.id_vars(target.head.get("id"))
        if not head_ids:
            raise LearningFailure(f"{goal.text()}: concept '{target.name}' has no ^id variables in its head")

        # steps 2-3: the graded core and the attributes it reads
        core = algebra.graded_core(algebra.inline_binds(target.veracity, target.binds))
        if goal.negated:
            core = ast.Call("-", (ast.Num(1.0), core))
        elements = [_Element(p.type, {s.attr: s.value for s in p.slots}) for p in target.elements]
        taken = _all_vars(target)
        read: dict[str, tuple[int, str]] = {}
        for var in sorted(free_vars(core)):
            for i, el in enumerate(elements):
                for attr, value in el.slots.items():
                    if isinstance(value, ast.Var) and value.name == var and attr != "id":
                        read.setdefault(var, (i, attr))
        if not read:
            raise LearningFailure(f"{goal.text()}: the veracity of '{target.name}' reads no attribute of its elements")

        # step 4: processes that change what the core reads
        instances = []
        for process in self.kb.processes.values():
            instances.extend(self._instances(process, elements, read, taken))
        if not instances:
            attrs = ", ".join(sorted({f"^{attr} of {elements[i].type}" for i, attr in read.values()}))
            raise LearningFailure(f"{goal.text()}: no process changes {attrs} (read by '{target.name}')")

        # steps 5-6: control attributes
        controls: dict[tuple[str, str], _Control] = {}
        for inst in instances:
            for _var, (etype, attr, evar) in inst.controls.items():
                bound = self.kb.control_max(etype, attr)
                if bound is not None and (etype, attr) not in controls:
                    controls[(etype, attr)] = _Control(etype, attr, evar, bound)
        candidates = [c for c in controls.values() if c.attr not in exclude]
        if not controls:
            raise LearningFailure(f"{goal.text()}: the processes that change it have no control attribute")
        if not candidates:
            changed = {var for inst in instances for var in inst.increments}
            unchanged = sorted(
                {f"^{attr} of {elements[i].type}" for var, (i, attr) in read.items() if var not in changed}
            )
            taken = ", ".join(sorted(c.attr for c in controls.values()))
            why = f"no process changes {', '.join(unchanged)}; " if unchanged else ""
            raise LearningFailure(
                f"{goal.text()}: {why}the processes that change the rest are driven by "
                f"{taken}, already set by the skill this goal serves"
            )

        library = FunctionLibrary(self.kb.functions)
        env = self._current_env(elements, head_ids, goal, state)
        if env is None:
            raise LearningFailure(f"{goal.text()}: its entities are not all perceived, so there is no state to analyse")
        changeable = {
            (ch.type, slot.attr)
            for p in self.kb.processes.values()
            for ch in p.changes
            for slot in ch.slots
            if slot.attr != "id"
        }
        learned = []
        known = []
        reasons = []
        for control in candidates:
            result = self._compile_affordance(core, elements, read, instances, control, library, env, changeable)
            if isinstance(result, str):
                reasons.append(f"^{control.attr}: {result}")
                continue
            sign, u_expr_of_sign, umax = result
            key = (target.name, goal.negated, control.entity_type, control.attr, sign)
            if key in self.keys:
                known.append(self.keys[key])
                continue
            skill, concept = self._forms(
                target, goal, elements, head_ids, control, sign, u_expr_of_sign, umax, instances
            )
            self.keys[key] = skill.name
            learned.append((skill, concept))
        if not learned and not known:
            raise LearningFailure(f"{goal.text()}: no control can raise '{target.name}' here ({'; '.join(reasons)})")
        return learned

    def _instances(
        self, process: ast.Process, elements: list[_Element], read: dict[str, tuple[int, str]], taken: set[str]
    ) -> list[_ProcessInstance]:
        out = []
        read_at = {(i, attr): var for var, (i, attr) in read.items()}
        for change in process.changes:
            ent = change.get("id")
            if not isinstance(ent, ast.Var):
                continue
            for i, el in enumerate(elements):
                if el.type != change.type:
                    continue
                if not any((i, s.attr) in read_at for s in change.slots if s.attr != "id"):
                    continue
                inst = self._unify(process, ent.name, i, elements, read_at, taken)
                if inst is not None and all(
                    inst.increments.keys() != o.increments.keys() or inst.process is not o.process for o in out
                ):
                    out.append(inst)
        return out

    def _unify(
        self,
        process: ast.Process,
        entity_var: str,
        index: int,
        elements: list[_Element],
        read_at: dict[tuple[int, str], str],
        taken: set[str],
    ) -> _ProcessInstance | None:
        """Map the process's variables into the merged concept's namespace."""
        names: dict[str, ast.Expr] = {}
        controls: dict[str, tuple[str, str, str]] = {}
        by_type: dict[str, list[int]] = {}
        for i, el in enumerate(elements):
            by_type.setdefault(el.type, []).append(i)
        pending_new: list[tuple[int, str, str]] = []
        for pattern in process.elements:
            pid = pattern.get("id")
            pid_name = pid.name if isinstance(pid, ast.Var) else None
            if pid_name == entity_var:
                j = index
            elif len(by_type.get(pattern.type, [])) == 1 and by_type[pattern.type][0] != index:
                j = by_type[pattern.type][0]
            else:
                j = None
            if j is None:
                elements.append(_Element(pattern.type, {}))
                j = len(elements) - 1
                by_type.setdefault(pattern.type, []).append(j)
            el = elements[j]
            for slot in pattern.slots:
                value = slot.value
                if (pattern.type, slot.attr) in self.kb.controls and isinstance(value, ast.Var):
                    evar = el.id_var() or _fresh("e", taken)
                    if el.id_var() is None:
                        el.slots["id"] = ast.Var(evar)
                    controls[value.name] = (pattern.type, slot.attr, evar)
                    continue
                mine = el.slots.get(slot.attr)
                if isinstance(value, ast.Var):
                    if value.name in names:
                        continue
                    if isinstance(mine, ast.Var):
                        names[value.name] = mine
                    elif mine is not None:
                        names[value.name] = mine  # a constant in the concept
                    else:
                        fresh = _fresh(value.name, taken)
                        el.slots[slot.attr] = ast.Var(fresh)
                        names[value.name] = ast.Var(fresh)
                        pending_new.append((j, slot.attr, fresh))
                elif isinstance(value, (ast.Num, ast.Sym, ast.Str)):
                    if mine is None:
                        el.slots[slot.attr] = value
                    elif isinstance(mine, (ast.Num, ast.Sym, ast.Str)) and mine != value:
                        return None  # the process never applies to this kind of entity
        # bound variables of the process, inlined into its increments
        defs: dict[str, ast.Expr] = dict(names)
        for b in process.binds:
            defs[b.var] = algebra.substitute(b.expr, defs)
        increments: dict[str, ast.Expr] = {}
        for change in process.changes:
            ent = change.get("id")
            target_id = defs.get(ent.name) if isinstance(ent, ast.Var) else None
            for j, el in enumerate(elements):
                if not (isinstance(target_id, ast.Var) and el.id_var() == target_id.name and el.type == change.type):
                    continue
                for slot in change.slots:
                    if slot.attr == "id" or (j, slot.attr) not in read_at:
                        continue
                    var = read_at[(j, slot.attr)]
                    delta = algebra.substitute(slot.value, defs)
                    increments[var] = ast.Call("+", (increments[var], delta)) if var in increments else delta
        if not increments:
            return None
        conditions = [
            algebra.rename_condition(c, {k: v.name for k, v in names.items() if isinstance(v, ast.Var)})
            for c in process.conditions
        ]
        return _ProcessInstance(process, increments, controls, conditions)

    def _current_env(self, elements, head_ids, goal: Goal, state: BeliefState) -> dict | None:
        ident = goal.id if isinstance(goal.id, tuple) else (goal.id,)
        if len(ident) != len(head_ids):
            return None
        env0 = dict(zip(head_ids, ident, strict=True))
        patterns = tuple(CPattern(el.pattern()) for el in elements)
        for env in match_elements(patterns, state.percepts, env0):
            return env
        return None

    def _u_expr(self, core, read, instances, control: _Control, sign: float) -> tuple[ast.Expr, bool]:
        """?next - ?now for a full-effect step of `control` with `sign`, others at rest."""
        value = ast.Num(sign * control.max)
        mapping: dict[str, list[ast.Expr]] = {}
        for inst in instances:
            ctl = {}
            drives = False
            for var, (etype, attr, _ev) in inst.controls.items():
                if (etype, attr) == (control.entity_type, control.attr):
                    ctl[var] = value
                    drives = True
                else:
                    ctl[var] = ast.Num(0.0)
            if inst.controls and not drives:
                continue  # driven only by other controls, which rest: no change in isolation
            for var, delta in inst.increments.items():
                mapping.setdefault(var, []).append(algebra.fold(algebra.substitute(delta, ctl)))
        nxt = {var: algebra.fold(ast.Call("+", (ast.Var(var), *deltas))) for var, deltas in mapping.items()}
        return ast.Call("-", (algebra.substitute(core, nxt), core)), bool(mapping)

    def _compile_affordance(self, core, elements, read, instances, control, library, env, changeable):
        """(sign, ?u expression, ?umax) for one control, or why there is none."""
        values = {}
        exprs = {}
        for sign in (1.0, -1.0):
            u_expr, changes = self._u_expr(core, read, instances, control, sign)
            if not changes:
                return "it drives no process that changes what the target reads"
            exprs[sign] = u_expr
            fn = compile_expr(u_expr, library)
            probes = _probes(env, _changeable_vars(elements, changeable) & free_vars(u_expr))
            values[sign] = [_safe(fn, e) for e in [env, *probes]]
        # The sign whose full effect helps most where it can help at all (the paper's
        # move-to is forward even at 120 degrees, where it waits for a turn); the
        # current state breaks ties (a right or a left turn, §4.4), then +.
        best = {s: max((x for x in v if x is not None), default=0.0) for s, v in values.items()}
        if max(best.values()) <= EPS:
            return "neither sign raises it, here or in any probe state"
        now = {s: v[0] if v[0] is not None else 0.0 for s, v in values.items()}
        if abs(best[1.0] - best[-1.0]) > SAME_BEST * max(abs(best[1.0]), abs(best[-1.0])):
            sign = 1.0 if best[1.0] > best[-1.0] else -1.0
        else:
            sign = 1.0 if now[1.0] >= now[-1.0] else -1.0
        umax = max((x for x in values[sign] if x is not None), default=0.0)
        return sign, exprs[sign], _round6(umax)

    def _forms(self, target, goal, elements, head_ids, control, sign, u_expr, umax, instances):
        stem = control.attr[:-5] if control.attr.endswith("-rate") else control.attr
        tname = ("not-" if goal.negated else "") + target.name
        skill_name = self._unique(f"{stem}-{'plus' if sign > 0 else 'minus'}-to-{tname}")
        concept_name = self._unique(f"affords-{skill_name}")
        id_value = target.head.get("id")
        head_args = tuple(ast.Var(v) for v in head_ids)
        # the affordance concept (§4.3)
        now = algebra.fold(u_expr.args[1])
        nxt = algebra.fold(u_expr.args[0])
        binds = (
            ast.Bind("now", now),
            ast.Bind("next", nxt),
            ast.Bind("u", ast.Call("-", (ast.Var("next"), ast.Var("now")))),
        )
        u = ast.Var("u")
        veracity = ast.Cond(
            (
                ast.CondClause(ast.Call("<=", (u, ast.Num(0.0))), ast.Num(0.0)),
                ast.CondClause(ast.Call(">=", (u, ast.Num(umax))), ast.Num(1.0)),
                ast.CondClause(ast.Sym("t"), ast.Call("/", (u, ast.Num(umax)))),
            )
        )
        used = free_vars(u_expr)
        concept_elements = tuple(
            _prune(el, used).pattern() for el in elements if _relevant(el, used, head_ids, control)
        )
        conditions = tuple(c for inst in instances for c in inst.conditions)
        concept = ast.Concept(
            head=ast.Pattern(concept_name, (ast.Slot("id", id_value),)),
            elements=concept_elements,
            conditions=conditions,
            binds=binds,
            veracity=veracity,
        )
        # the skill (§4.2)
        target_pattern = ast.Pattern(target.name, (ast.Slot("id", id_value),))
        skill = ast.Skill(
            head=ast.Head(skill_name, head_args),
            elements=tuple(el.pattern(only_ids=True) for el in elements if _relevant(el, used, head_ids, control)),
            conditions=(ast.Pattern(concept_name, (ast.Slot("id", id_value),)),),
            control=(
                ast.Pattern(
                    control.entity_type,
                    (
                        ast.Slot("id", ast.Var(control.entity_var)),
                        ast.Slot(control.attr, ast.Sym("+" if sign > 0 else "-")),
                    ),
                ),
            ),
            target=ast.Not(target_pattern) if goal.negated else target_pattern,
        )
        return skill, concept

    def _unique(self, name: str) -> str:
        taken = set(self.kb.skills) | set(self.kb.concepts)
        if name not in taken:
            return name
        n = 2
        while f"{name}-{n}" in taken:
            n += 1
        return f"{name}-{n}"


# ---------------------------------------------------------------- helpers


def skill_key(skill: ast.Skill) -> tuple | None:
    """(target, negated, control type, control attribute, sign) of a one-control
    qualitative skill, the identity under which learning never duplicates."""
    if skill.target is None or len(skill.control) != 1:
        return None
    pattern = skill.control[0]
    slots = [s for s in pattern.slots if s.attr != "id"]
    if len(slots) != 1 or not isinstance(slots[0].value, ast.Sym) or slots[0].value.name not in "+-":
        return None
    negated = isinstance(skill.target, ast.Not)
    tp = skill.target.pattern if negated else skill.target
    return (tp.type, negated, pattern.type, slots[0].attr, 1.0 if slots[0].value.name == "+" else -1.0)


def _all_vars(concept: ast.Concept) -> set[str]:
    out: set[str] = set()
    for p in (concept.head, *concept.elements):
        out |= set(algebra.pattern_vars(p))
    for b in concept.binds:
        out.add(b.var)
    out |= {"now", "next", "u"}
    return out


def _fresh(base: str, taken: set[str]) -> str:
    name = base
    n = 2
    while name in taken:
        name = f"{base}{n}"
        n += 1
    taken.add(name)
    return name


def _relevant(el: _Element, used: set[str], head_ids, control: _Control) -> bool:
    """Keep elements that carry the head's ids, the control's entity, or used attributes."""
    if el.id_var() in head_ids or el.id_var() == control.entity_var:
        return True
    return any(isinstance(v, ast.Var) and v.name in used for v in el.slots.values())


def _prune(el: _Element, used: set[str]) -> _Element:
    """Drop attribute slots the affordance does not read (ids and constants stay)."""
    slots = {a: v for a, v in el.slots.items() if a == "id" or not isinstance(v, ast.Var) or v.name in used}
    return _Element(el.type, slots)


def _changeable_vars(elements, changeable: set[tuple[str, str]]) -> set[str]:
    """Variables holding attributes some process changes (the state can move there)."""
    out = set()
    for el in elements:
        for attr, value in el.slots.items():
            if isinstance(value, ast.Var) and (el.type, attr) in changeable:
                out.add(value.name)
    return out


def _probes(env: dict, inputs: set[str]) -> list[dict]:
    """The current state with one changeable input at a time set to 0: the states the
    learner looks at, beside the current one, to judge a control's best case and its
    full effect (docs/semantics.md). Negating inputs was tried and dropped: a negated
    distance is no state the world can reach, and it skewed the choice of sign."""
    out = []
    for var in sorted(inputs):
        value = env.get(var)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value == 0:
            continue
        out.append({**env, var: 0.0})
    return out


def _round6(x: float) -> float:
    """x to six significant digits, for readable learned knowledge (0.01, not
    0.009999999999999981). Rounding up by a hair only leaves the affordance a hair
    below 1 at full effect, which counts as achieved at any threshold below 1."""
    return float(f"{x:.6g}")


def _safe(fn, env: dict) -> float | None:
    try:
        v = fn(env)
    except PugError:
        return None
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def _with_comment(form, comment: str):
    import dataclasses

    return dataclasses.replace(form, comment=comment)


# ---------------------------------------------------------------- writing learned knowledge

HEADER = ";;; Knowledge learned by pug (pug learn). Edit freely; reload with --kb."


def learned_source(session, out_path: Path | None) -> str:
    """Every learned form as .pug, after includes of the knowledge it builds on."""
    kb = session.kb
    base = Path(out_path).resolve().parent if out_path is not None else Path.cwd()
    lines = [HEADER, f";;; scenario {session.scenario.name} ({session.scenario_file})", ""]
    for file in session.kb_files:
        real = Path(file).resolve()
        rel = os.path.relpath(real, base)
        # a relative include keeps a project movable; far-away files are named absolutely
        lines.append(print_form(ast.Include(rel if rel.count("..") <= 2 else str(real))))
    text = "\n".join(lines) + "\n"
    if kb.learned:
        text += "\n" + "\n\n".join(print_form(f) for f in kb.learned) + "\n"
    return text


def write_learned(session, path: Path, *, force: bool = False) -> None:
    """Write atomically; refuse to replace a file pug did not write, unless forced."""
    from pug.fmt import write_atomic

    path = Path(path)
    if path.exists() and not force:
        try:
            head = path.read_text(encoding="utf-8", errors="replace").splitlines()[:1]
        except OSError:
            head = []
        if head != [HEADER]:
            raise PugError(
                Span(str(path), 1, 1), "refusing to overwrite a file that pug learn did not write (use --force)"
            )
    try:
        write_atomic(path, learned_source(session, path))
    except OSError as exc:
        raise PugError(None, f"cannot write {path}: {exc.strerror or exc}") from None
