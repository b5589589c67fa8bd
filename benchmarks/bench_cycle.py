"""Decision-cycle and expression benchmarks (run on demand: python benchmarks/bench_cycle.py).

1. Microseconds per decision cycle *without planning by simulation*: percepts ->
   Inference.infer -> TaskPlanner.plan -> StateProcessor.controls, for one robot and
   1, 4, 10 and 100 objects (one target at distance 3 and angle 30, so move-to and
   turn-right-to both run, §3.3; the rest obstacles at seeded random places), with
   the rover knowledge base and the hand-written Table 2 skills.
2. Compiled expressions (pug.expr.compile_expr) against the naive tree walk
   (pug.expr.evaluate) on the same expressions: the rover's veracities, binds and *dd.

Targets (issue 3): <= 100 us per cycle with 4 objects; cost linear in objects;
compiled >= 10x faster than the walk.
"""

from __future__ import annotations

import argparse
import gc
import math
import random
import sys
import time
import timeit
from pathlib import Path

from pug.beliefs import Inference
from pug.expr import compile_expr, evaluate
from pug.session import bundled
from pug.state import Goal, StateProcessor
from pug.syntax import ast
from pug.syntax.loader import load
from pug.task import TaskPlanner
from pug.worlds.rover2d import Rover2D

SIZES = (1, 4, 10, 100)
CYCLE_TARGET_US = 100.0
SPEEDUP_TARGET = 10.0


# ---------------------------------------------------------------- worlds with n objects


def _slot(attr, value):
    return ast.Slot(attr, ast.Num(value) if isinstance(value, (int, float)) else ast.Sym(value))


def _pattern(etype, **attrs):
    return ast.Pattern(etype, tuple(_slot(k.replace("_", "-"), v) for k, v in attrs.items()))


def world_with(n: int, seed: int = 1) -> Rover2D:
    """The robot at (2, 5) heading 0; O1 the target 3 away at 30 degrees to the right;
    n - 1 obstacles of radius 0.3 placed at random without overlaps."""
    rng = random.Random(seed)
    rx, ry = 2.0, 5.0
    entities = [_pattern("robot", id="R1", x=rx, y=ry, heading=0.0, radius=0.15, fuel=50.0)]
    tx, ty = rx + 3.0 * math.cos(math.radians(-30.0)), ry + 3.0 * math.sin(math.radians(-30.0))
    entities.append(_pattern("object", id="O1", type="target", x=tx, y=ty, radius=0.4))
    placed = [(rx, ry, 0.15), (tx, ty, 0.4)]
    k = 1
    while len(entities) < n + 1:
        x, y = rng.uniform(0.3, 9.7), rng.uniform(0.3, 9.7)
        if all(math.hypot(x - px, y - py) > pr + 0.3 + 0.05 for px, py, pr in placed):
            k += 1
            entities.append(_pattern("object", id=f"O{k}", type="obstacle", x=x, y=y, radius=0.3))
            placed.append((x, y, 0.3))
            if len(placed) > 400:  # the 10 x 10 world is full
                break
    return Rover2D(ast.Scenario("bench", "rover2d", tuple(entities)))


def _best_us(fn, number: int, repeat: int) -> float:
    """Best time of `repeat` runs of `number` calls, in us a call (after a warm-up)."""
    for _ in range(number):
        fn()
    gc.collect()
    # CPU time of this process: wall time on the shared machine jumps by 10x when a
    # neighbour takes the core (the 6.4 ms "superlinear" reading at 100 objects)
    times = timeit.repeat(fn, number=number, repeat=repeat, timer=time.process_time)
    return min(times) / number * 1e6


def bench_cycles(kb, repeat: int) -> list[dict]:
    inference = Inference(kb)
    processor = StateProcessor(kb, inference)
    planner = TaskPlanner(processor)
    goals = [Goal("robot-at", ("R1", "O1"))]
    threshold = 0.99
    rows = []
    for n in SIZES:
        world = world_with(n)
        percepts = world.perceive()

        def cycle(percepts=percepts):
            state = inference.infer(percepts)
            trees = planner.plan(goals, state, threshold)
            intentions = [i for t in trees for i in t.executing()]
            return processor.controls(intentions, state)

        controls = cycle()
        assert ("R1", "move-rate") in controls and ("R1", "turn-rate") in controls, controls
        number = max(5, 200 // n)  # short repeats, many of them: the best dodges noise
        row = {"objects": n, "cycle": _best_us(cycle, number, repeat)}
        row["infer"] = _best_us(lambda p=percepts: inference.infer(p), number, repeat)
        state = inference.infer(percepts)
        row["plan"] = _best_us(lambda s=state: planner.plan(goals, s, threshold), number, repeat)
        intentions = [i for t in planner.plan(goals, state, threshold) for i in t.executing()]
        row["controls"] = _best_us(lambda s=state, i=intentions: processor.controls(i, s), number, repeat)
        row["perceive"] = _best_us(world.perceive, number, repeat)
        row["beliefs"] = sum(1 for _ in state.all())
        rows.append(row)
    return rows


def bench_agent(kb, sizes=(1, 4, 10, 30, 100), cycles: int = 20) -> list[dict]:
    """The whole Agent.step (perceive, infer, task and motion planning with mental
    simulation, controls, act) on the same worlds, the goal robot-at O1: CPU time a
    cycle over `cycles` cycles after the first, the states simulated in them, and the
    cost of one simulated state (the time inside the simulator's rollouts over the
    states they simulated)."""
    from pug.agent import Agent
    from pug.simulate import Simulator

    goal = ast.Pattern("robot-at", (ast.Slot("id", ast.Tuple((ast.Sym("R1"), ast.Sym("O1")))),))
    rows = []
    for n in sizes:
        world = world_with(n)
        scenario = ast.Scenario("bench", "rover2d", world.scenario.entities, goals=(goal,))
        agent = Agent(kb, scenario, world, max_cycles=cycles + 1)
        agent.step()  # builds the code specialised to these entities
        simulator = agent.motion.simulator
        before = simulator.states_simulated
        spent = [0.0]
        rollout = Simulator.rollout

        def timed(self, *args, rollout=rollout, spent=spent, **kwargs):
            start = time.process_time()
            try:
                return rollout(self, *args, **kwargs)
            finally:
                spent[0] += time.process_time() - start

        Simulator.rollout = timed
        try:
            start, k = time.process_time(), 0
            while k < cycles and not agent.step().done:
                k += 1
            whole = time.process_time() - start
        finally:
            Simulator.rollout = rollout
        states = simulator.states_simulated - before
        rows.append(
            {
                "objects": n,
                "cycle_ms": whole / max(k, 1) * 1e3,
                "states": states / max(k, 1),
                "state_us": spent[0] / states * 1e6 if states else float("nan"),
            }
        )
    return rows


# ---------------------------------------------------------------- expressions


def _cases(kb, library):
    """(label, expression, environment): the rover's veracities and binds, and *dd."""
    env = {
        "d": 2.7,
        "a": 23.0,
        "m": 0.1,
        "rr": 0.15,
        "or": 0.4,
        "b": 2.15,
        "u": 0.08,
        "ahead": 1.2,
        "aside": 0.3,
        "w": 0.6,
        "g": 0.2,
        "t": 3.0,
        "r": "R1",
        "o": "O1",
    }
    out = []
    for concept in kb.concepts.values():
        local = dict(env)  # a bind sees the binds before it
        for b in concept.binds:
            out.append((f"{concept.name} {b.var}", b.expr, dict(local)))
            local[b.var] = evaluate(b.expr, local, library)
        if concept.veracity is not None:
            out.append((f"{concept.name} veracity", concept.veracity, local))
    for process in kb.processes.values():
        local = dict(env)
        for b in process.binds:
            local[b.var] = evaluate(b.expr, local, library)
        for p in process.changes:
            for s in p.slots:
                if s.attr != "id":
                    out.append((f"{process.name} ^{s.attr}", s.value, local))
    return out


def bench_exprs(kb, repeat: int) -> list[dict]:
    inference = Inference(kb)
    library = inference.library
    rows = []
    for label, e, env in _cases(kb, library):
        compiled = compile_expr(e, library)
        a, b = compiled(env), evaluate(e, env, library)
        assert a == b or abs(a - b) < 1e-12, (label, a, b)
        number = 2_000
        tc = _best_us(lambda c=compiled, v=env: c(v), number, repeat)
        tr = _best_us(lambda f=compiled.fn, v=env: f(v), number, repeat)
        tw = _best_us(lambda x=e, v=env: evaluate(x, v, library), number // 4, repeat)
        rows.append({"expression": label, "compiled": tc, "raw": tr, "walk": tw, "speedup": tw / tc})
    return rows


# ---------------------------------------------------------------- output


def _linear_fit(points):
    """Least squares t = a + b n; with the worst |residual| / t."""
    n = len(points)
    mx = sum(x for x, _ in points) / n
    my = sum(y for _, y in points) / n
    b = sum((x - mx) * (y - my) for x, y in points) / sum((x - mx) ** 2 for x, _ in points)
    a = my - b * mx
    return a, b, max(abs(y - (a + b * x)) / y for x, y in points)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=25, help="timing repeats (the best is kept)")
    args = ap.parse_args(argv)
    kb = load([str(bundled("kb/rover-skills.pug"))])
    print(f"python {sys.version.split()[0]}  (best of {args.repeat} repeats)\n")

    rows = bench_cycles(kb, args.repeat)
    print("decision cycle without planning by simulation (percepts -> infer -> task plan -> controls)")
    print(
        f"{'objects':>7} {'beliefs':>7} {'cycle us':>9} {'infer':>8} {'plan':>8} {'controls':>8} "
        f"{'us/object':>9} {'(perceive)':>10}"
    )
    for r in rows:
        print(
            f"{r['objects']:>7} {r['beliefs']:>7} {r['cycle']:>9.1f} {r['infer']:>8.1f} {r['plan']:>8.1f} "
            f"{r['controls']:>8.1f} {r['cycle'] / r['objects']:>9.1f} {r['perceive']:>10.1f}"
        )
    by_n = {r["objects"]: r["cycle"] for r in rows}
    a, b, worst_fit = _linear_fit([(r["objects"], r["cycle"]) for r in rows])
    ok_cycle = by_n[4] <= CYCLE_TARGET_US
    linear = worst_fit <= 0.25
    print(f"\n  4 objects: {by_n[4]:.1f} us  (target <= {CYCLE_TARGET_US:.0f} us: {'met' if ok_cycle else 'MISSED'})")
    print(
        f"  least-squares fit: {a:.1f} us + {b:.2f} us x objects, worst relative residual {worst_fit:.0%} "
        f"({'linear' if linear else 'NOT linear'})"
    )

    arows = bench_agent(kb)
    print("\nwhole Agent.step with motion planning (the robot among n - 1 obstacles), CPU")
    print(f"{'objects':>7} {'ms/cycle':>9} {'states/cycle':>12} {'us/state':>9} {'us/state/object':>15}")
    for r in arows:
        print(
            f"{r['objects']:>7} {r['cycle_ms']:>9.3f} {r['states']:>12.1f} {r['state_us']:>9.1f} "
            f"{r['state_us'] / r['objects']:>15.2f}"
        )
    print("  (a cycle costs states/cycle x us/state: the search judges more sets among more obstacles)")

    erows = bench_exprs(kb, args.repeat)
    print("\ncompiled expressions vs the naive tree walk (us per evaluation)")
    width = max(len(r["expression"]) for r in erows)
    print(f"{'expression':<{width}} {'compiled':>9} {'(raw fn)':>9} {'walk':>8} {'speedup':>8}")
    for r in erows:
        print(
            f"{r['expression']:<{width}} {r['compiled']:>9.2f} {r['raw']:>9.2f} {r['walk']:>8.2f} {r['speedup']:>7.1f}x"
        )
    geo = math.exp(sum(math.log(r["speedup"]) for r in erows) / len(erows))
    total = sum(r["walk"] for r in erows) / sum(r["compiled"] for r in erows)
    worst = min(erows, key=lambda r: r["speedup"])
    ok_expr = total >= SPEEDUP_TARGET and geo >= SPEEDUP_TARGET
    print(
        f"\n  all {len(erows)} expressions once: walk {sum(r['walk'] for r in erows):.1f} us, compiled "
        f"{sum(r['compiled'] for r in erows):.1f} us: {total:.1f}x; geometric mean {geo:.1f}x "
        f"(target >= {SPEEDUP_TARGET:.0f}x: {'met' if ok_expr else 'MISSED'})"
    )
    print(
        f"  smallest gain: {worst['expression']} {worst['speedup']:.1f}x (raw generated function "
        f"{worst['walk'] / worst['raw']:.1f}x; the rest is the fault-checking wrapper)"
    )
    return 0 if ok_cycle and linear and ok_expr else 1


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    raise SystemExit(main())
