"""Motion planning (paper §2.2, §5.4): greedy search through intention sets, starting
from the task plan's intentions, each candidate judged by its simulated utility.

When simulation predicts a belief with negative utility (a collision), the planner
introduces a maintenance subgoal on the concept that leads to it: the negation of each
concept in that belief's :conditions (the paper's (not (in-collision-cone ...))), or of
the belief itself when it has none. Skills for the subgoal are retrieved — and, when
none exist, learned — through the task planner's means-ends machinery (a retrieval
failure 'where' motion-planning). A search step adds the intentions serving one
maintenance subgoal, or drops one intention with the intentions that support it
(never one serving a goal directly: standing still must not look like a plan); the best
improving step is taken until none improves. The goals' final veracity breaks ties.
Where a subgoal's intentions drive a control opposite to ones already in the set, each
side is also offered alone (`_with_group`); the side the chosen plan takes is told
(`on_side`, the trace's `side` event). A plan whose controls cancel now (the stop
rule's test, `stops.cancelling`) while nothing else acts goes nowhere, like one that
stalls: a task-plan intention summed with a maintenance one only creeps toward the
point where they balance, so another side is taken (`_unstall`).

The chosen set is a commitment: while the task plan's own intentions are predicted
safe they run as they are; otherwise the last motion plan is kept as long as its
simulation predicts no harm: its maintenance intentions while their subgoals are
unmet (`_still_valid`), or the very set the search chose while the world does what its
trajectory predicted (`_foresaw`: a search from a predicted state would see nothing new
but the horizon's last state).
A search fails when it finds no harmless plan that moves, or when the world has gone
nowhere for a whole horizon (the progress its plans predicted is not coming true).
When HOPELESS_AFTER searches in a row fail, the search backs off: the last one's best
plan runs for 1, 2, 4 ... up to MAX_SKIP cycles before the next search (hopeless
instances would otherwise search every cycle to the limit), but never once it is
predicted to make contact.

A goal whose progress is blocked (two horizons that closed less than BLOCKED_GAIN of
what it lacks while searches ran: a local minimum, such as the face of a wall between
the robot and its target) gets a *detour*: a belief of a concept the knowledge base gives neither a value
(a motive) nor a role (a condition of a concept or skill), over the goal's first
participant, not yet true and never tried — in the rover kb, `robot-in-gap`, the
midpoint of an open gap the robot fits through. The nearest one (the highest veracity)
is pursued as the goal in its place, with the search's maintenance as for any goal,
until it holds or goes nowhere for a horizon; then planning returns to the goal.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from pug.beliefs import Belief, BeliefState, instantiate
from pug.simulate import Simulator, Trajectory
from pug.state import Goal, Intention, StateProcessor
from pug.stops import CANCEL_CYCLES, ZERO, cancelling
from pug.syntax import ast
from pug.task import GoalNode, TaskPlanner

MAX_STEPS = 4
HOPELESS_AFTER = 8  # failed searches in a row (no harmless, moving plan) before backing off
MAX_SKIP = 16  # at most this many cycles between searches while they keep failing
STALL = 1e-4  # goal veracity gained over a horizon below which a plan goes nowhere
CONTACT = 0.5  # a predicted harm this true is a contact; below it, a near miss
DEEPER = 1e-6  # a harm truer than now by more than this, one step on, is a deeper breach
TOUCH, DEEPER_BREACH = 2, 1  # what a one-step prediction does (`_touches`)
PROGRESS_WEIGHT = 1.0  # weight of the goals' final veracity in a trajectory's value
BLOCKED_HORIZONS = 2  # a window this many horizons long judges whether progress is blocked
BLOCKED_GAIN = 0.05  # progress is blocked when the window closed less of what the goals lack
# cycles in a row the plan run drives controls that cancel (nothing else acting) that block
# progress at once: half the stop rule's CANCEL_CYCLES, so the planner acts before it stops
CANCEL_BLOCKS = CANCEL_CYCLES // 2


@dataclass(frozen=True, slots=True)
class Side:
    """A control that intentions of one candidate would drive opposite ways, and the
    side the plan took: `kept` drive it, `over` were left out of the plan."""

    control: tuple  # (entity id, attribute)
    kept: tuple[Intention, ...]
    over: tuple[Intention, ...]

    def record(self) -> dict:
        ident, attr = self.control
        return {
            "entity": ident,
            "attribute": attr,
            "kept": [i.text() for i in self.kept],
            "over": [i.text() for i in self.over],
            "text": self.text(),
        }

    def text(self) -> str:
        ident, attr = self.control
        kept = " and ".join(i.text() for i in self.kept)
        over = " and ".join(i.text() for i in self.over)
        return f"{ident} ^{attr}: {kept} over {over}"


def _never_negative(e: ast.Expr | None) -> bool:
    """True when every value the expression can take is a constant >= 0."""
    match e:
        case ast.Num(value=v):
            return v >= 0
        case ast.Cond(clauses=cs):
            return all(_never_negative(c.value) for c in cs)
        case ast.Call(op="if", args=(_, a, b)):
            return _never_negative(a) and _never_negative(b)
    return False


def _place(goal: Goal) -> tuple:
    """A detour's identity: its concept, its first participant (the agent) and the set
    of the others, whatever their order."""
    ident = goal.id if isinstance(goal.id, tuple) else (goal.id,)
    return goal.predicate, ident[0], frozenset(ident[1:])


def _condition_type(condition: ast.Condition) -> str:
    return condition.pattern.type if isinstance(condition, ast.Not) else condition.type


def _leading(node: GoalNode) -> set[Intention]:
    """The intentions that serve a goal most directly: its own that run, or, while all
    of them wait, the leading ones of the subgoals they wait on (the turn that brings
    the approach's affordance up). Dropping them all would leave nothing serving the
    goal, so a search never does: standing still must not look like a plan."""
    running = {opt.intention for opt in node.options if opt.executing}
    if running:
        return running
    out: set[Intention] = set()
    for sub in [*node.conditions, *(sub for opt in node.options for sub in opt.subgoals)]:
        out |= _leading(sub)
    return out


def supporters(nodes: list[GoalNode]) -> dict[Intention, set[Intention]]:
    """intention -> the intentions in its subgoal subtrees (those that serve it)."""
    out: dict[Intention, set[Intention]] = {}

    def walk(node: GoalNode) -> None:
        for opt in node.options:
            below: set[Intention] = set()
            for sub in opt.subgoals:
                below.update(sub.executing())
                walk(sub)
            out.setdefault(opt.intention, set()).update(below)

    for n in nodes:
        walk(n)
    return out


class MotionPlanner:
    def __init__(
        self,
        processor: StateProcessor,
        task: TaskPlanner,
        threshold: float,
        simulator: Simulator | None = None,
        on_side: Callable[[Side], None] | None = None,
    ) -> None:
        self.processor = processor
        self.on_side = on_side  # told each side the plan newly takes (the trace's `side` event)
        self.sides: list[Side] = []  # the sides the last search's plan took
        self._told: list[Side] = []
        self.task = task
        self.threshold = threshold
        self.simulator = simulator or Simulator(processor)
        self.maintenance: list[GoalNode] = []  # subgoals introduced on the last search
        self.committed: list[Intention] = []
        self._last_dropped: list[Intention] = []
        self._maintaining: dict[Intention, Goal] = {}  # chosen maintenance intention -> its subgoal
        self._negative_motives = [m for m in processor.kb.motives if not _never_negative(m.function)]
        self._clean = True  # whether the last search found a harmless plan that moves
        self._failed = 0  # searches in a row that did not
        self._skip = 0  # cycles left before searching again (hopeless for now)
        self._searched_base: list[Intention] = []
        self._best = -1.0  # the goals' best summed veracity observed in the world so far
        self._since_best = 0  # cycles planned since the world last beat it
        self._chosen: Trajectory | None = None  # the trajectory the last search chose
        self._expected: Trajectory | None = None  # what the plan in force predicts from here
        self._window: deque[float] = deque(maxlen=BLOCKED_HORIZONS * self.simulator.horizon + 1)  # summed veracities
        self._planned = 0  # cycles planned
        self._searched = -1  # the cycle of the last search
        self._goals: list[Goal] = []  # the goals the last plan was made for (a detour's, during one)
        self._harmless = False  # whether the plan just made was simulated this cycle with no harm
        self._candidates: list[tuple] = []  # (value, set, trajectory) this cycle's search judged
        self.vetoed: list[Intention] = []  # the last plan refused for predicted contact, else []
        self.affordances: dict[Intention, float] = {}  # the last plan's, in the state it was planned in
        self.detour: Goal | None = None  # pursued in the goal's place while progress is blocked
        self.tried: set[Goal] = set()  # detours reached or abandoned: never taken again
        self._cancelled = 0  # cycles in a row the plan returned drove controls that cancel
        self._cancel_parts: dict = {}  # the last such plan's cancelling controls
        self._serving: frozenset[Intention] = frozenset()  # the detour's own intentions

    def carry(self, previous: MotionPlanner) -> None:
        """Keep a detour under way, and those tried, across a rebuild of the planners
        (learning recompiles them, and a detour's own skills are learned as it starts)."""
        self.detour, self.tried = previous.detour, previous.tried

    @property
    def searched_now(self) -> bool:
        """Whether the last `plan` call searched (the trace's plan mode)."""
        return self._searched == self._planned

    def value(self, trajectory: Trajectory, goals: list[Goal]) -> float:
        final = trajectory.states[-1] if trajectory.states else None
        progress = sum(g.veracity(final) for g in goals) if final is not None else 0.0
        return trajectory.utility + PROGRESS_WEIGHT * progress

    def plan(self, trees: list[GoalNode], state: BeliefState) -> list[Intention]:
        """The intentions to run this cycle; their affordances are left in `affordances`."""
        self._harmless, self._candidates = False, []
        chosen = self._plan(trees, state)
        self.vetoed = []
        if not self._harmless:  # a plan simulated harmless this cycle cannot touch next step
            chosen = self._veto(chosen, state)
        # a side holds while the plan has the side it kept and not the one over-ruled
        held = [s for s in self.sides if all(i in chosen for i in s.kept) and not any(i in chosen for i in s.over)]
        if self.on_side is not None:
            for side in held:
                if side not in self._told:
                    self.on_side(side)
        self._told = held
        skills = self.processor.skills
        self.affordances = {i: skills[i.skill].affordance(i, state) for i in chosen}
        self._cancel_parts = self._cancels(chosen, state, self.affordances)  # read by _blocked and _give_way
        self._cancelled = self._cancelled + 1 if self._cancel_parts else 0
        return chosen

    def _plan(self, trees: list[GoalNode], state: BeliefState) -> list[Intention]:
        trees = self._detour_trees(trees, state)
        goals = self._goals = [t.goal for t in trees]
        now = sum(g.veracity(state) for g in goals)
        if now > self._best + STALL:
            self._best, self._since_best = now, 0
        else:
            self._since_best += 1
        self._planned += 1
        self._window.append(now)
        base: list[Intention] = []
        for tree in trees:
            for i in tree.executing():
                if i not in base:
                    base.append(i)
        if not self._harm_possible(state):
            self._harmless = True
            return base  # simulation could show no harm: no belief a negative motive values
        # an avoidance under way continues while it is predicted safe: switching back to
        # the bare task plan as soon as the danger leaves the horizon makes the robot
        # dither at its edge
        kept = self._still_valid(self.committed, base, state)
        if kept:
            t = self.simulator.rollout(state, kept, goals, self.threshold)
            if not t.negatives and not self._nowhere(kept, t, state, goals):
                self.committed, self._expected, self._harmless = kept, None, True
                return kept
        trajectory = self.simulator.rollout(state, base, goals, self.threshold)
        if not trajectory.negatives:
            self.committed, self._expected, self._failed, self._skip = base, None, 0, 0
            self._harmless = True
            return base
        if self._foresaw(state, base, goals):
            self._harmless = True  # its rollout from here predicts no harm
            return self.committed
        if self._skip > 0 and base == self._searched_base and self.committed:
            # hopeless for now: every recent search failed; keep its best and search
            # later, unless that plan is now predicted to make contact (a rollout the
            # simulator mostly reuses while the world follows its prediction)
            if not self._contact(self.simulator.rollout(state, self.committed, goals, self.threshold)):
                self._skip -= 1
                return self.committed
        self.committed = self.search(trees, state, base, trajectory, goals)
        self._searched = self._planned
        self._expected = self._chosen
        self._harmless = self._chosen is not None and not self._chosen.negatives
        # a search fails when it finds no harmless plan that moves, or when the world has
        # gone nowhere for a whole horizon: the progress its plans predicted did not come
        # true (a robot dithering against a wall), so searching every cycle buys nothing
        going = self._since_best <= self.simulator.horizon
        self._failed = 0 if self._clean and going else self._failed + 1
        self._searched_base = base
        if self._failed >= HOPELESS_AFTER:  # back off: 1, 2, 4 ... MAX_SKIP cycles
            self._skip = min(2 ** (self._failed - HOPELESS_AFTER), MAX_SKIP)
        return self.committed

    def _detour_trees(self, trees: list[GoalNode], state: BeliefState) -> list[GoalNode]:
        """The trees to plan for: the goals' own, or a detour's while one is under way.
        A detour starts when the goals' progress is blocked, and ends when it holds or
        the world has gone nowhere toward it for a horizon."""
        detour = self.detour
        if detour is not None:
            v = detour.veracity(state)
            if v >= self.threshold or self._blocked(1):
                if v < self.threshold:
                    self._give_way()
                self.tried.add(detour)
                self.detour = detour = None
                self._restart()
        elif self._blocked(len(trees)):
            detour = self._choose_detour([t.goal for t in trees], state)
        if detour is None:
            return trees
        node = self.task.expand(detour, state, self.threshold, 0, frozenset(), (), "motion-planning")
        if not node.executing() and not self.task.learned:  # no skill serves it, none was learned
            self.tried.add(detour)
            self.detour = None
            return trees
        if detour != self.detour:  # a new detour: the search's history was about the goals
            self.detour = detour
            self._restart()
        self._serving = frozenset(node.executing())
        return [node]

    def _blocked(self, n: int) -> bool:
        """Whether the progress of the n goals planned for is blocked: over the whole
        window the world closed less than BLOCKED_GAIN of what they lacked at its start,
        while the task plan was predicted to do harm (a search ran: a plan merely turning
        toward its target, or slowing near it, is not blocked). Failed searches alone do
        not block: among obstacles they come and go on the way, and taking a detour on 4
        in a row sent clutter's robot from gap to gap (docs/sweeps.md)."""
        if self._cancelled >= CANCEL_BLOCKS:
            return True
        w = self._window
        if len(w) < w.maxlen or self._searched < self._planned - len(w):
            return False
        return w[-1] - w[0] < BLOCKED_GAIN * (n - w[0])

    def _give_way(self) -> None:
        """A detour abandoned while its intentions and others drive a control opposite
        ways (a gap's approach against the margin's move-away) gives way: the trace's
        `side` event tells the control, the intentions kept and the detour's left."""
        if self.on_side is None:
            return
        for key, parts in self._cancel_parts.items():
            over = tuple(i for i, _v in parts if i in self._serving)
            kept = tuple(i for i, _v in parts if i not in self._serving)
            if over and kept:
                self.on_side(Side(key, kept, over))

    def _restart(self) -> None:
        """Forget the search's history: it was about other goals."""
        self._best, self._since_best, self._failed, self._skip = -1.0, 0, 0, 0
        self._cancelled, self._cancel_parts = 0, {}
        self._window.clear()
        self.committed, self._expected, self._chosen, self._searched_base = [], None, None, []

    def _choose_detour(self, goals: list[Goal], state: BeliefState) -> Goal | None:
        """The nearest untried detour: the belief of highest veracity (below the
        threshold, above 0) of a concept with neither value nor role, whose first
        participant is the goals' first (the agent the goal is about). A detour is a
        place named by its participants: the same ones in another order name the same
        place (the gap between B1 and B2 is the gap between B2 and B1), tried once."""
        kb = self.processor.kb
        self.processor.inference.complete(state)  # the cycle inferred only what it reads
        roles = {m.head.type for m in kb.motives} | {g.predicate for g in goals}
        for form in (*kb.concepts.values(), *kb.skills.values()):
            roles.update(_condition_type(c) for c in form.conditions)
        agents = {g.id[0] if isinstance(g.id, tuple) else g.id for g in goals}
        tried = {_place(g) for g in self.tried}
        best: tuple | None = None
        for name in sorted(set(kb.concepts) - roles):
            for belief in state.beliefs.get(name, {}).values():
                ident = belief.id if isinstance(belief.id, tuple) else (belief.id,)
                goal = Goal(name, belief.id)
                if ident[0] in agents and 0.0 < belief.veracity < self.threshold and _place(goal) not in tried:
                    key = (belief.veracity, belief.text())
                    if best is None or key[0] > best[0]:
                        best = (*key, goal)
        return best[2] if best else None

    def _foresaw(self, state: BeliefState, base: list[Intention], goals: list[Goal]) -> bool:
        """Whether the last search's plan still stands without searching again: the world
        did what its trajectory predicted (the observed state is the predicted one, to the
        simulator's REUSE_TOLERANCE), the task plan is the one it was searched for, and
        rolled on from here (the shifted prediction and one new state at the horizon's
        end, all a new search would see that the last did not) it still predicts no harm
        and progresses. A plan that foresees harm is searched again every cycle: keeping
        one whose harm the search had weighed let a near miss grow into contact."""
        expected = self._expected
        if expected is None or not expected.states or base != self._searched_base or not self.committed:
            return False
        if not self.simulator.predicted(state, expected.states[0]):
            return False
        t = self.simulator.rollout(state, self.committed, goals, self.threshold)
        if t.negatives or self._nowhere(self.committed, t, state, goals):
            return False
        self._expected = t
        return True

    def _harm_possible(self, state: BeliefState) -> bool:
        """Whether some belief exists that a motive might value below zero. Entities do
        not appear in simulation, so without one no trajectory can have negative utility."""
        return any(state.beliefs.get(m.head.type) for m in self._negative_motives)

    def _still_valid(self, committed: list[Intention], base: list[Intention], state: BeliefState) -> list[Intention]:
        """The last plan's maintenance intentions, while their subgoals are unmet, added to
        the task plan's current intentions (minus those the last plan had dropped)."""
        skills = self.processor.skills
        extra = [
            i
            for i in committed
            if i not in base
            and i in self._maintaining
            and i.skill in skills
            and self._maintaining[i].veracity(state) < self.threshold
        ]
        if not extra:
            return []
        dropped = set(self._last_dropped)
        return [i for i in base if i not in dropped] + extra

    def search(self, trees, state, base, trajectory, goals) -> list[Intention]:
        roots = set().union(*(_leading(tree) for tree in trees))
        self.maintenance = []
        current, best = base, self.value(trajectory, goals)
        options = self._maintenance_options(trajectory, state)
        tried: set[tuple] = {tuple(base)}
        seen = [(best, base, trajectory)]  # every candidate judged: (value, set, trajectory)
        sides: dict[tuple, tuple] = {tuple(base): ()}  # candidate -> the sides it took
        for _ in range(MAX_STEPS):
            support = supporters(list(trees) + self.maintenance)
            candidates: list[list[Intention]] = []
            for group in options:
                for cand, taken in self._with_group(current, group, roots, support):
                    if tuple(cand) not in sides:
                        candidates.append(cand)
                        sides[tuple(cand)] = sides[tuple(current)] + taken
            for i in current:
                if i not in roots:
                    gone = {i} | support.get(i, set())
                    cand = [j for j in current if j not in gone]
                    if tuple(cand) not in sides:
                        candidates.append(cand)
                        sides[tuple(cand)] = sides[tuple(current)]
            scored = []
            for cand in candidates:
                tried.add(tuple(cand))
                t = self.simulator.rollout(state, cand, goals, self.threshold)
                scored.append((self.value(t, goals), cand))
                seen.append((self.value(t, goals), cand, t))
                for group in self._maintenance_options(t, state):  # new dangers met on the way
                    if group not in options:
                        options.append(group)
            if not scored:
                break
            value, cand = max(scored, key=lambda s: s[0])
            if value <= best + 1e-9:
                break
            current, best = cand, value
        summed = current
        self._candidates = seen
        current = self._unstall(current, seen, state, goals)
        chosen = self._chosen = next((t for _v, c, t in seen if c == current), None)
        self._clean = chosen is not None and not chosen.negatives and not self._nowhere(current, chosen, state, goals)
        self._last_dropped = [i for i in base if i not in current]
        self.sides = [
            Side(key, kept, over)
            for key, kept, over in sides.get(tuple(current), ())
            if all(i in current for i in kept)
        ]
        if current != summed:  # a plan whose controls cancelled gave way: the side it left
            for key, parts in self._cancels(summed, state).items():
                kept = tuple(i for i, _v in parts if i in current)
                over = tuple(i for i, _v in parts if i not in current)
                if kept and over and Side(key, kept, over) not in self.sides:
                    self.sides.append(Side(key, kept, over))
        self._maintaining = {}
        for node in self.maintenance:
            for i in node.executing():
                if i in current:
                    self._maintaining.setdefault(i, node.goal)
        return current

    def _nowhere(self, intentions, trajectory: Trajectory, state: BeliefState, goals: list[Goal]) -> bool:
        """A plan that goes nowhere: it stalls, or its controls cancel now."""
        return self._stalls(trajectory, state, goals) or bool(self._cancels(intentions, state))

    def _cancels(self, intentions, state: BeliefState, affordances: dict | None = None) -> dict:
        """The controls that the intentions, run now, drive opposite ways so that they
        take away more than half of each other's effect (the stop rule's test,
        `stops.cancelling`), while no other control acts: key -> [(intention, value)].
        Summed, such a plan creeps toward the point where the two balance (an approach
        pushing into a collision cone that a maintenance skill backs out of), and its
        simulation shows a little progress every cycle that never adds up to arriving;
        it is judged as going nowhere, so another side is taken (`_unstall`)."""
        skills = self.processor.skills
        if affordances is None:
            affordances = {i: skills[i.skill].affordance(i, state) for i in intentions}
        running = [i for i in intentions if affordances[i] > 0.0]
        attrs: set = set()
        for i in running:  # controls cancel only where two pulls drive one attribute
            cskill = skills[i.skill]
            if cskill.drives_an_attr_twice or not attrs.isdisjoint(cskill.control_attrs):
                break
            attrs |= cskill.control_attrs
        else:
            return {}
        parts: dict[tuple, list] = {}
        for i in running:
            for ident, attr, value in skills[i.skill].control_values(i, state):
                parts.setdefault((ident, attr), []).append((i, value))
        cancel = cancelling(parts)
        if not cancel or any(k not in cancel and abs(sum(v for _i, v in p)) > ZERO for k, p in parts.items()):
            return {}  # nothing cancels, or another control acts (a turn while the moves cancel)
        return cancel

    def _stalls(self, trajectory: Trajectory, state: BeliefState, goals: list[Goal]) -> bool:
        """No progress toward the goals over the horizon."""
        if not trajectory.states:
            return True
        now = sum(g.veracity(state) for g in goals)
        return sum(g.veracity(trajectory.states[-1]) for g in goals) <= now + STALL

    def _veto(self, chosen: list[Intention], state: BeliefState) -> list[Intention]:
        """Never command a contact that mental simulation sees one step ahead. Whatever
        path chose the plan (kept, foreseen, searched, backed off), when its one-step
        prediction holds a harm fully true that is not fully true now (every graded
        harm of the rover kb reaches 1 exactly at contact), or one at least CONTACT true
        and truer than now (a deeper breach of the margin), it gives way to the best
        fallback that does not: the plan, or any candidate this cycle's search judged,
        or either without the intentions driving one control (in the rover: keep the
        turn and stand still, or keep the move and do not turn). The search may have
        found every candidate making contact within a step or two (clutter seed 345,
        cycle 228): the least bad of them is still a contact. With no fallback, no
        intention runs (standing still changes nothing the agent controls) and the next
        cycle searches afresh rather than keep or back off with the vetoed plan; but a
        plan that only deepens a breach, where standing still deepens it too (a drift
        the controls cannot stop within a step), stands: nothing does better."""
        breach = self._touches(chosen, state)
        if not breach:
            return chosen
        self.vetoed = chosen
        fallbacks: list[list[Intention]] = []
        for plan in [chosen, *(c for _v, c, _t in self._candidates)]:
            keys = sorted({k for i in plan for k in self._signs(i)}, key=str)
            for f in [plan, *([i for i in plan if key not in self._signs(i)] for key in keys)]:
                if f and f != chosen and f not in fallbacks:
                    fallbacks.append(f)
        safe = [f for f in fallbacks if not self._touches(f, state)]
        if not safe:
            if breach == DEEPER_BREACH and self._touches([], state):
                self.vetoed = []
                return chosen
            self.committed, self._expected, self._skip = [], None, 0
            return []
        goals = self._goals
        return max(safe, key=lambda f: self.value(self.simulator.rollout(state, f, goals, self.threshold), goals))

    def _touches(self, intentions: list[Intention], state: BeliefState) -> int:
        """TOUCH when the plan's one-step prediction holds a harm fully true that is not
        now (a contact), else DEEPER_BREACH when it holds a harm at least CONTACT true
        that is truer than now (in the rover kb every graded harm is half true at half
        its margin, 0.05 from the surface), else 0."""
        step = self.simulator.rollout(state, intentions, self._goals, self.threshold, horizon=1)
        now = {b.key: b.veracity for name in self.simulator.valued for b in state.beliefs.get(name, {}).values()}
        out = 0
        for _s, b in step.negatives:
            before = now.get(b.key, 0.0)
            if b.veracity >= 1.0 > before:
                return TOUCH
            if b.veracity >= CONTACT and b.veracity > before + DEEPER:
                out = DEEPER_BREACH
        return out

    @staticmethod
    def _contact(trajectory: Trajectory) -> bool:
        """Whether some harm it predicts is at least half true (a contact, not a near miss)."""
        return any(b.veracity >= CONTACT for _s, b in trajectory.negatives)

    def _unstall(self, chosen, seen, state, goals) -> list[Intention]:
        """A plan that goes nowhere is a failure too. When the best plan stalls or its
        controls cancel, take the best one that progresses, without cancelling, while
        every harm it predicts stays less than half true (a near miss, never a contact);
        if there is none, the safe stall stands."""
        by_set = {tuple(c): t for _v, c, t in seen}
        if tuple(chosen) in by_set and not self._nowhere(chosen, by_set[tuple(chosen)], state, goals):
            return chosen
        moving = [(v, c) for v, c, t in seen if not self._nowhere(c, t, state, goals) and not self._contact(t)]
        return max(moving, key=lambda vc: vc[0])[1] if moving else chosen

    def _with_group(self, current, group, roots, support) -> list[tuple[list[Intention], tuple]]:
        """Ways to take up one maintenance subgoal's intentions — all of them, or only
        the skill serving the subgoal itself — each with the sides it took: a tuple of
        ((entity, attribute), kept intentions, intentions left out) per control.

        Control values add, so an intention of the group that drives a control the
        other way from one already in the set may cancel it (a robot pulled back as
        hard as it is pushed stands still). Besides the plain sum (a brake that only
        slows can be the safe choice), each side is offered alone: the group's side,
        replacing the opposing intentions with those that support them — never one of
        the task plan's own (standing still must not look like a plan) — and the
        current side, the group coming without its opposing members and what supports
        them. Simulation judges them like any other candidates."""
        head = group[0]
        out: list[tuple[list[Intention], tuple]] = []

        def offer(cand: list[Intention], sides: tuple) -> None:
            if cand != current and all(cand != c for c, _s in out):
                out.append((cand, sides))

        for chosen in (group, [head]):
            summed = current + [i for i in chosen if i not in current]
            clashes = self._clashes(chosen, current)
            if clashes:
                theirs = {i for _k, _mine, other in clashes for i in other}
                if not theirs & roots:
                    gone = set().union(*({i} | support.get(i, set()) for i in theirs))
                    cand = [i for i in current if i not in gone] + [i for i in chosen if i not in current]
                    offer(cand, tuple((k, tuple(mine), tuple(other)) for k, mine, other in clashes))
                mine_all = {i for _k, mine, _o in clashes for i in mine}
                dropped = set().union(*({i} | support.get(i, set()) for i in mine_all))
                cand = current + [i for i in chosen if i not in dropped and i not in current]
                offer(cand, tuple((k, tuple(other), tuple(mine)) for k, mine, other in clashes))
            offer(summed, ())
        return out

    def _clashes(self, chosen: list[Intention], current: list[Intention]) -> list[tuple]:
        """Per (entity, attribute): the chosen intentions and the current ones that
        drive it opposite ways."""
        out = []
        signed = {i: self._signs(i) for i in (*chosen, *current)}
        keys = {k for i in chosen for k in signed[i]}
        for key in sorted(keys, key=str):
            for sign in (1.0, -1.0):
                mine = [i for i in chosen if signed[i].get(key) == sign]
                other = [i for i in current if signed[i].get(key) == -sign and i not in chosen]
                if mine and other:
                    out.append((key, mine, other))
        return out

    def _signs(self, intention: Intention) -> dict[tuple, float]:
        """(entity id, attribute) -> the sign the intention drives it with."""
        cskill = self.processor.skills[intention.skill]
        env = intention.bindings()
        return {(instantiate(c.entity, env), c.attr): c.sign for c in cskill.controls if c.sign}

    def _maintenance_options(self, trajectory: Trajectory, state: BeliefState) -> list[list[Intention]]:
        """For each negative belief the trajectory predicts, the intentions serving its
        maintenance subgoals. A subgoal already met now (the obstacle is not yet in the
        cone, the robot not yet too close) is expanded in the predicted state where its
        danger first appears, so skills are retrieved, and learned, for the state they
        will act in, ahead of need; their affordances are 0 until that state comes near,
        so in a rollout they stand guard and act only then."""
        groups: list[list[Intention]] = []
        soonest = trajectory.negatives[0][0] if trajectory.negatives else 0
        ahead = None  # the full belief state where the first danger is predicted
        for belief in trajectory.first_negatives():
            for goal in self.maintenance_goals(belief):
                if any(node.goal == goal for node in self.maintenance):
                    continue
                where = state
                if goal.veracity(state) >= self.threshold:
                    # met now: prepare for the first danger only; later ones follow from
                    # a plan that does not avoid it, and are judged once it does
                    if not any(s == soonest and b.key == belief.key for s, b in trajectory.negatives):
                        continue
                    ahead = ahead or self.processor.inference.infer(trajectory.states[soonest].percepts)
                    where = ahead
                node = self.task.expand(goal, where, self.threshold, 0, frozenset(), (), "motion-planning")
                self.maintenance.append(node)
                group = node.executing()
                if group:
                    groups.append(group)
        return groups

    def maintenance_goals(self, belief: Belief) -> list[Goal]:
        """(not C) for each concept C in the negative belief's conditions, else (not B)."""
        concept = self.processor.kb.concepts.get(belief.predicate)
        if concept is None:
            return [Goal(belief.predicate, belief.id, True)]
        env = self.processor.inference.by_name[belief.predicate].head.match(belief.slots, {}) or {}
        out = []
        for cond in concept.conditions:
            if isinstance(cond, ast.Not) or cond.type not in self.processor.kb.concepts:
                continue
            out.append(Goal(cond.type, instantiate(cond.get("id"), env), True))
        return out or [Goal(belief.predicate, belief.id, True)]
