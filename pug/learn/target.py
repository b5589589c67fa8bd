"""Stage 1 of learning, target analysis (paper §4.2, preliminary steps 2-4).

From a goal on concept T (maybe negated): T's :veracity read through its :binds, its
*graded core* (the expression the veracity clips, pug/algebra.py; ``1 - core`` for a
negated goal), the clipped veracity itself (the executed control step depends on it,
§3.1), T's elements and which attribute of which element each variable of the core
reads. Pure: it reads the knowledge base and returns a `Target`.
"""

from __future__ import annotations

from dataclasses import dataclass

from pug import algebra, scope
from pug.memory import KnowledgeBase
from pug.scope import free_vars
from pug.state import Goal
from pug.syntax import ast


class LearningFailure(Exception):
    """Why no skill could be learned for a goal (printed and traced, never raised out)."""


@dataclass(frozen=True, slots=True)
class Target:
    concept: ast.Concept
    negated: bool
    head_ids: tuple[str, ...]
    core: ast.Expr  # graded core, in T's variables (1 - core for a negated goal)
    veracity: ast.Expr  # the veracity V the skill's control step (1 - V) reads, clipped to [0, 1]
    elements: tuple[ast.Pattern, ...]
    reads: tuple[tuple[str, int, str], ...]  # (variable, element index, attribute) the core reads
    taken: frozenset[str]  # the variables of T's head and elements: fresh names avoid them
    functions: tuple[ast.Function, ...] = ()  # T's core and veracity as functions, when new
    ahead: int = 0  # steps of lookahead folded into the core (chains, see `lookahead`)

    @property
    def name(self) -> str:
        return self.concept.name

    def read_at(self) -> dict[tuple[int, str], str]:
        return {(i, attr): var for var, i, attr in self.reads}


def analyse_target(kb: KnowledgeBase, goal: Goal) -> Target:
    concept = kb.concepts.get(goal.predicate)
    if concept is None:
        raise LearningFailure(f"{goal.text()}: no concept defines '{goal.predicate}'")
    if concept.veracity is None:
        raise LearningFailure(f"{goal.text()}: concept '{concept.name}' has no :veracity to analyse")
    head_ids = tuple(scope.id_vars(concept.head.get("id")))
    if not head_ids:
        raise LearningFailure(f"{goal.text()}: concept '{concept.name}' has no ^id variables in its head")
    full = algebra.inline_binds(concept.veracity, concept.binds)
    core, veracity, functions = _as_functions(kb, concept.name, algebra.graded_core(full), algebra.clip01(full))
    if goal.negated:
        core = ast.Call("-", (ast.Num(1.0), core))
        veracity = ast.Call("-", (ast.Num(1.0), veracity))
    reads: dict[str, tuple[int, str]] = {}
    for var in sorted(free_vars(core)):
        for i, p in enumerate(concept.elements):
            for slot in p.slots:
                if slot.attr != "id" and isinstance(slot.value, ast.Var) and slot.value.name == var:
                    reads.setdefault(var, (i, slot.attr))
    if not reads:
        raise LearningFailure(f"{goal.text()}: the veracity of '{concept.name}' reads no attribute of its elements")
    taken = set()  # T's binds are inlined into its functions, so only element variables stay
    for p in (concept.head, *concept.elements):
        taken |= set(scope.pattern_vars(p))
    return Target(
        concept=concept,
        negated=goal.negated,
        head_ids=head_ids,
        core=core,
        veracity=veracity,
        elements=concept.elements,
        reads=tuple((v, i, a) for v, (i, a) in sorted(reads.items())),
        taken=frozenset(taken),
        functions=functions,
    )


def _as_functions(kb: KnowledgeBase, name: str, core: ast.Expr, veracity: ast.Expr):
    """T's graded core and clipped veracity as calls of two functions, ``*T`` and
    ``*T-v``, over the variables they read: a learned affordance then names its
    target instead of inlining it, and recursion stays linear in size. Functions
    already in the knowledge base with the same body are reused."""
    params = tuple(sorted(free_vars(core) | free_vars(veracity)))
    calls, new = [], []
    for fname, body in ((f"*{name}", core), (f"*{name}-v", veracity)):
        fn = ast.Function(fname, params, body)
        n = 2
        while fname in kb.functions and kb.functions[fname] != fn:
            fname = f"*{name}-{n}" if not fn.name.endswith("-v") else f"*{name}-{n}-v"
            fn = ast.Function(fname, params, body)
            n += 1
        if fname not in kb.functions:
            new.append(fn)
        calls.append(ast.Call(fname, tuple(ast.Var(p) for p in params)))
    return calls[0], calls[1], tuple(new)


def lookahead(target: Target, elements: tuple[ast.Pattern, ...], drift: dict[str, list[ast.Expr]], taken) -> Target:
    """The target one step ahead (paper §7, "deeper lookahead"): its core with every
    attribute it reads advanced by the increments of the processes that no control
    drives (`drift`: variable -> increments). A control that changes only a *rate*
    (a valve's opening, a cart's velocity) then shows in the core: the level the rate
    moves is read through it. The new core reads the merged `elements`."""
    mapping = {v: algebra.fold(ast.Call("+", (ast.Var(v), *ds))) for v, ds in drift.items()}
    core = algebra.fold(algebra.substitute(target.core, mapping))
    reads: dict[str, tuple[int, str]] = {}
    for var in sorted(free_vars(core)):
        for i, p in enumerate(elements):
            for slot in p.slots:
                if slot.attr != "id" and isinstance(slot.value, ast.Var) and slot.value.name == var:
                    reads.setdefault(var, (i, slot.attr))
    return Target(
        concept=target.concept,
        negated=target.negated,
        head_ids=target.head_ids,
        core=core,
        veracity=target.veracity,
        elements=elements,
        reads=tuple((v, i, a) for v, (i, a) in sorted(reads.items())),
        taken=frozenset(taken),
        functions=target.functions,
        ahead=target.ahead + 1,
    )
