"""How far pug's decision cycle and mental simulation are from hand-written Python
(issue 11; run on demand: python benchmarks/bench_ratio.py [--rounds N]).

Three measurements, taken in one process and interleaved (round after round, the
best of each kept; CPU time of this process, so a busy neighbour on the shared CPU
hurts less, and all three alike):

1. **hand loop**: turn-and-approach's math written out below as plain Python — the
   egocentric percepts, the veracities of robot-at and of the three affordance
   concepts, the two controls by S x M x (1 - V) with the §3.3 gating, and the
   rover2d world update — in microseconds a cycle. It reproduces pug's own run (the
   same number of cycles to the goal, checked below), so it is the same work.
2. **decision cycle**: `Agent.run()` on scenarios/turn-and-approach.pug with
   kb/rover-skills.pug and no learning (perceive, infer, task and motion planning,
   controls, act, step; the trace is off): the cycles after the first, per cycle (the
   first builds the code specialised to the entities; the whole run per cycle is
   printed too).
3. **simulated state**: the obstacle demo (scenarios/avoid-obstacles.pug) learning
   from scratch; the time spent inside the simulator's rollouts divided by the
   number of states simulated. The whole run per simulated state is printed too.

Targets (issue 11): decision cycle <= 20x the hand loop; simulated state <= 20x.
"""

from __future__ import annotations

import argparse
import gc
import math
import sys
import time
from pathlib import Path

from pug.session import bundled, make_session

CYCLE_TARGET = 20.0
STATE_TARGET = 20.0


# ---------------------------------------------------------------- the hand loop


def hand_loop(max_cycles: int = 1000) -> int:
    """turn-and-approach with the hand skills, written out; returns the cycles taken."""
    x, y, heading, fuel = 2.0, 5.0, 90.0, 50.0  # the robot R1
    ox, oy, rr, orad = 5.0, 5.0, 0.15, 0.4  # the target O1
    cos, sin, atan2, sqrt, hypot = math.cos, math.sin, math.atan2, math.sqrt, math.hypot
    rad, deg = math.radians, math.degrees
    for cycle in range(max_cycles + 1):
        # perceive: distance between centres, angle positive to the right
        dx, dy = ox - x, oy - y
        d = hypot(dx, dy)
        a = (heading - deg(atan2(dy, dx)) + 180.0) % 360.0 - 180.0
        if a == -180.0:
            a = 180.0
        # robot-at
        b = d - (rr + orad)
        v_at = 0.0 if b > 10.0 else (1.0 if b <= 0.0 else (10.0 - b) / 10.0)
        if v_at >= 0.99:
            return cycle
        # affords-move-to: u = -(*dd d a 0.1)
        u = d - sqrt(max(0.0, d * d + 0.01 - 0.2 * d * cos(rad(a))))
        v_mv = 0.0 if u <= 0.0 else (1.0 if u >= 0.1 else u / 0.1)
        v_right = 0.0 if a <= 0.0 else (1.0 if a >= 5.0 else a / 5.0)
        v_left = 0.0 if a >= 0.0 else (1.0 if a <= -5.0 else a / -5.0)
        # controls: move-to runs when it affords anything; a turn serves affords-move-to
        m = 0.1 * (1.0 - v_at) if v_mv > 0.0 else 0.0
        t = 0.0
        if v_mv < 0.99:
            if v_right > 0.0 and v_right >= v_left:
                t = 5.0 * (1.0 - v_mv)
            elif v_left > 0.0:
                t = -5.0 * (1.0 - v_mv)
        m = max(-0.1, min(0.1, m))
        t = max(-5.0, min(5.0, t))
        # the world steps: move (clamped to fuel and the square), refuse overlaps, turn
        if abs(m) > fuel:
            m = math.copysign(fuel, m)
        h = rad(heading)
        nx = min(max(x + m * cos(h), rr), 10.0 - rr)
        ny = min(max(y + m * sin(h), rr), 10.0 - rr)
        gap = hypot(ox - nx, oy - ny) - (rr + orad)
        if not (gap < 0.0 and gap < d - (rr + orad)):
            fuel -= hypot(nx - x, ny - y)
            x, y = nx, ny
        heading = (heading - t + 180.0) % 360.0 - 180.0
    return max_cycles


# ---------------------------------------------------------------- pug


def pug_cycle() -> tuple[float, float, int]:
    """(seconds of the cycles after the first, seconds of the whole Agent.run(), its
    cycles): turn-and-approach, hand skills. The first cycle builds the code
    specialised to the scenario's entities; the steady cycle is the one compared."""
    session = make_session(bundled("scenarios/turn-and-approach.pug"), [bundled("kb/rover-skills.pug")], learn=False)
    agent = session.agent
    start = time.process_time()
    agent.step()
    first = time.process_time()
    result = agent.run()
    end = time.process_time()
    return end - first, end - start, result.cycles


def pug_simulation() -> tuple[float, float, int]:
    """(seconds inside rollouts, seconds of the whole run, states simulated): the
    obstacle demo learning from scratch. The simulator's entry points are timed on the
    class, so the simulators rebuilt after learning are timed too."""
    from pug.simulate import Simulator

    session = make_session(bundled("scenarios/avoid-obstacles.pug"), learn=True)
    spent = [0.0]
    depth = [0]
    originals = {name: getattr(Simulator, name) for name in ("rollout", "rollouts") if hasattr(Simulator, name)}

    def timed(fn):
        def inner(*args, **kwargs):
            depth[0] += 1
            start = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                depth[0] -= 1
                if depth[0] == 0:  # one entry point may call another: count once
                    spent[0] += time.process_time() - start

        return inner

    for name, fn in originals.items():
        setattr(Simulator, name, timed(fn))
    try:
        start = time.process_time()
        session.agent.run()
        whole = time.process_time() - start
    finally:
        for name, fn in originals.items():
            setattr(Simulator, name, fn)
    return spent[0], whole, session.agent.motion.simulator.states_simulated


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds (the best of each is kept)")
    args = ap.parse_args(argv)

    hand_cycles = hand_loop()
    _, _, pug_cycles = pug_cycle()
    # the same math: the hand loop reaches the goal on the same cycle as pug
    assert abs(hand_cycles - pug_cycles) <= 1, (hand_cycles, pug_cycles)

    hand_best = cycle_best = run_best = state_best = whole_best = math.inf
    states = 0
    for _ in range(args.rounds):
        gc.collect()
        start = time.process_time()
        for _ in range(20):
            hand_loop()
        hand_best = min(hand_best, (time.process_time() - start) / (20 * hand_cycles))
        gc.collect()
        steady, run, cycles = pug_cycle()
        cycle_best = min(cycle_best, steady / (cycles - 1))
        run_best = min(run_best, run / cycles)
        gc.collect()
        inside, whole, states = pug_simulation()
        state_best = min(state_best, inside / states)
        whole_best = min(whole_best, whole / states)

    cycle_ratio = cycle_best / hand_best
    state_ratio = state_best / hand_best
    print(f"python {sys.version.split()[0]}, best of {args.rounds} interleaved rounds")
    print(f"hand loop (turn-and-approach, {hand_cycles} cycles):   {hand_best * 1e6:8.2f} us a cycle")
    print(
        f"pug decision cycle (same scenario, hand skills):  {cycle_best * 1e6:8.2f} us a cycle   "
        f"{cycle_ratio:6.1f}x  (target <= {CYCLE_TARGET:.0f}x: {'met' if cycle_ratio <= CYCLE_TARGET else 'MISSED'})"
    )
    print(f"  whole Agent.run() per cycle, building its code on cycle 0: {run_best * 1e6:.2f} us")
    print(
        f"pug simulated state (obstacle demo, learning):    {state_best * 1e6:8.2f} us a state   "
        f"{state_ratio:6.1f}x  (target <= {STATE_TARGET:.0f}x: {'met' if state_ratio <= STATE_TARGET else 'MISSED'})"
    )
    print(f"  {states} states simulated; whole run per simulated state {whole_best * 1e6:.2f} us")
    return 0 if cycle_ratio <= CYCLE_TARGET and state_ratio <= STATE_TARGET else 1


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    raise SystemExit(main())
