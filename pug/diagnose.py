"""Why a run that did not reach its goals settled where it did, told after the run by
`pug run` and `pug learn` when the agent's own model can tell.

One diagnosis: **drift balancing the step** (docs/learning.md section 2, "Drift against
the step"). A skill's step is §3.1's S x M x (1 - V), weaker the nearer its target is to
the goal; where the world's own processes pull the other way (a leak, cooling), the run
settles at the veracity where the two cancel. It is told when, over the run's last
WINDOW cycles, a goal below the threshold held while controls were set, and the agent's
model, stepped once from the last state with every control at rest, predicts that the
goal falls: the controls were only holding the balance.

"Held" means no new high: the best veracity of the window's second half differs from
that of its first by less than HELD of what the goal still lacks (at that pace it would
need some 2,000 cycles more). A goal that settles still holds, and so does one that
jitters in a band round the balance, as a skill stopping and restarting makes it do,
so long as the jitter repeats within half the window; a goal still rising does not.
"""

from __future__ import annotations

from collections.abc import Sequence

WINDOW = 20  # cycles the goal must have held still
HELD = 0.01  # the share of what the goal lacks its veracity may move by over them
FALLS = 1e-9  # how far drift alone must lower it in one step


def drift_balance(agent, records: Sequence) -> list[str]:
    """One sentence for each goal held short of the threshold by drift balancing the
    skills' steps (`records`: the run's last cycles, `agent.CycleRecord`s)."""
    if agent.result is None or agent.result.achieved or len(records) < WINDOW:
        return []
    window = list(records)[-WINDOW:]
    last = window[-1]
    if not any(abs(v) > FALLS for r in window for v in r.controls.values()):
        return []  # nothing was acting: no step to balance
    alone = agent.motion.simulator.step(last.state, [])
    out = []
    for goal in agent.goals:
        held = [goal.veracity(r.state) for r in window]
        best, low = max(held), min(held)
        half = WINDOW // 2
        if best >= agent.threshold or abs(max(held[half:]) - max(held[:half])) > HELD * (agent.threshold - best):
            continue
        fall = held[-1] - goal.veracity(alone)
        if fall > FALLS:
            band = f" (jittering down to {low:.3f})" if f"{low:.3f}" != f"{best:.3f}" else ""
            out.append(
                f"{goal.text()} held at {best:.3f} < {agent.threshold:g}{band} for the last {WINDOW} cycles while its "
                f"skills acted; with every control at rest the world's own processes lower it by {fall:.3g} a "
                "cycle, so the skills' steps S x M x (1 - V) only balance that drift. A stronger control, a "
                "lower :threshold or a skill with a PUG/U control of higher gain reaches it (docs/learning.md, "
                '"Drift against the step")'
            )
    return out
