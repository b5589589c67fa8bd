"""`pug explain TRACE [--cycle N | --at-stop]`: why the agent did what it did, read from a
run's trace (docs/trace.md).

At a cycle: the goals beside the threshold, the beliefs with veracities and utilities,
the task plan's AND tree with affordances and why each intention runs or waits (§3.3),
the motion-plan candidates with their simulated utilities and the chosen set, and the
controls with the intentions that set them. The tree, candidates and contributions
need a trace written at level `plans` or above; a `cycles` trace says so.

At the stop (the default): the real cause — controls that cancel (the attribute, the
intentions and their values, since which cycle), an affordance that fell to 0 and
when, a goal that crept toward its threshold without reaching it, retrieval failures
that never ended, fuel — then the last cycle as above.
"""

from __future__ import annotations

from pug.errors import PugError
from pug.trace import read_records

EVENTS = ("retrieval-failure", "learned", "learning-failure", "collision", "cancel", "side")  # told at their cycle
ZERO_SHOWN = 8  # beliefs at veracity 0 and utility 0 are counted, not listed, beyond this
CREEP = 0.05  # a goal this close below its threshold, still rising, is creeping toward it


class Run:
    """A trace's records, indexed."""

    def __init__(self, records: list[dict], name: str = "trace") -> None:
        self.name = name
        self.records = records
        self.header = next((r for r in records if r["type"] == "header"), {})
        self.cycles = {r["cycle"]: r for r in records if r["type"] == "cycle"}
        self.plans = {r["cycle"]: r for r in records if r["type"] == "plan"}
        self.stop = next((r for r in reversed(records) if r["type"] == "stop"), None)
        self.summary = next((r for r in reversed(records) if r["type"] == "summary"), None)
        options = self.header.get("options", {})
        self.threshold = options.get("threshold")
        self.level = self.header.get("trace_level", "cycles")
        if not self.cycles:
            raise PugError(None, f"trace {name} holds no cycle records")

    def of(self, kind: str, cycle: int | None = None) -> list[dict]:
        return [r for r in self.records if r["type"] == kind and (cycle is None or r.get("cycle") == cycle)]

    @property
    def last(self) -> int:
        return max(self.cycles)


def explain_file(path, cycle: int | None = None) -> list[str]:
    run = Run(read_records(path), str(path))
    if cycle is not None and cycle not in run.cycles:
        raise PugError(None, f"trace {path} has no cycle {cycle} (it holds cycles {min(run.cycles)} to {run.last})")
    lines = heading(run)
    if cycle is None:
        lines += ["", *stop_lines(run)]
        cycle = run.last
    lines += ["", *cycle_lines(run, cycle)]
    return lines


def heading(run: Run) -> list[str]:
    h = run.header
    where = f"scenario {h.get('scenario', '?')} ({h.get('world', '?')})" if h else "a run with no header record"
    out = [f"{run.name}: {where}, trace level {run.level}"]
    if run.summary is not None:
        s = run.summary
        outcome = "achieved" if s["achieved"] else "not achieved"
        crashes = f", {s['collisions']} collisions" if s.get("collisions") else ""
        out.append(f"outcome: {outcome} after {s['cycles']} cycles{crashes}")
    return out


def story(r: dict) -> tuple[tuple[str, str], str] | None:
    """A story record in words: ((label, rich style), the rest), or None for other kinds.
    The console, `pug explain` and `pug view` tell events the same way."""
    kind = r["type"]
    if kind == "retrieval-failure":
        return ("no skill", "yellow"), f" for {r['goal']} ({r['where']})"
    if kind == "learned":
        where = f" — {r['where']}" if r.get("where") else ""
        return (f"learned {r['kind']}", "bold green"), f" {r['name']} for {r['goal']}{where}"
    if kind == "learning-failure":
        return ("cannot learn", "bold red"), f": {r['message']}"
    if kind == "intention-started":
        return ("start", "cyan"), f" {r['intention']} ({r['reason']})"
    if kind == "intention-stopped":
        return ("stop", "magenta"), f" {r['intention']} ({r['reason']})"
    if kind == "collision":
        a, b = (list(r["entities"]) + ["?", "?"])[:2]
        return ("collision", "bold red"), f" {a} touches {b}"
    if kind == "cancel":
        return ("controls cancel", "bold yellow"), f" {r['text']}"
    if kind == "side":
        return ("one side", "yellow"), f" {r['text']}"
    if kind == "stop":
        return ("run stops", "bold red"), f": {r['reason']}"
    return None


# ---------------------------------------------------------------- the stop


def stop_lines(run: Run) -> list[str]:
    stop, last = run.stop, run.last
    reason = stop["reason"] if stop else (run.summary or {}).get("reason", "the trace ends")
    out = [f"why the run stopped at cycle {last}: {reason}"]
    out += ["  " + c for c in causes(run)]
    return out


def causes(run: Run) -> list[str]:
    """The cause of the stop, in words, from the stop record and the run's history."""
    stop = run.stop or {}
    cause = stop.get("cause") or {}
    out = []
    if stop.get("achieved"):
        return [f"every goal reached the threshold {run.threshold}"]
    if cause.get("kind") == "cancel":
        parts = " and ".join(f"{c['intention']} {c['value']:+.4g}" for c in cause["contributions"])
        out.append(
            f"{cause['entity']} ^{cause['attribute']}: {parts} cancel since cycle {cause['since']}, "
            "and the goals have not progressed since"
        )
        served = goals_served(run.plans.get(run.last))
        whose = [
            f"{c['intention']} serves {served[c['intention']]}"
            for c in cause["contributions"]
            if c["intention"] in served
        ]
        if len({served.get(c["intention"]) for c in cause["contributions"]}) > 1 and len(whose) > 1:
            out.append(
                "they serve different goals, which pull this control in opposite directions: " + "; ".join(whose)
            )
    elif cause.get("kind") == "idle":
        out.append(f"{cause['why']} since cycle {cause['since']}")
    out += fallen_affordances(run)
    out += open_failures(run)
    out += goal_shortfalls(run)
    for c in run.of("cancel"):
        if cause.get("kind") != "cancel" or c["since"] != cause.get("since"):
            out.append(f"at cycle {c['cycle']}: {c['text']}")
    collisions = run.of("collision")
    if collisions:
        shown = ", ".join(f"cycle {c['cycle']} ({' with '.join(c['entities'])})" for c in collisions[:5])
        out.append(f"{len(collisions)} collision{'s' if len(collisions) != 1 else ''}: {shown}")
    return out


def goals_served(plan: dict | None) -> dict[str, str]:
    """intention text -> the top-level goal whose tree it runs in (from a plan record)."""
    out: dict[str, str] = {}

    def walk(node: dict, top: str) -> None:
        for opt in node.get("options", []):
            out.setdefault(opt["intention"], top)
            for sub in opt["subgoals"]:
                walk(sub, top)

    for tree in (plan or {}).get("tree", []):
        walk(tree, tree["goal"])
    return out


def fallen_affordances(run: Run) -> list[str]:
    """Intentions that stopped because their affordance fell to 0 and never restarted."""
    started_after: dict[str, int] = {}
    for r in run.of("intention-started"):
        started_after[r["intention"]] = r["cycle"]
    out = []
    for r in run.of("intention-stopped"):
        if r["reason"] == "affordance fell to 0" and started_after.get(r["intention"], -1) < r["cycle"]:
            out.append(f"the affordance of {r['intention']} fell to 0 at cycle {r['cycle']}")
    return out


def open_failures(run: Run) -> list[str]:
    """Goals with no skill whose failure was never followed by learning for them."""
    learned = {r["goal"]: r["cycle"] for r in run.of("learned")}
    out = []
    for r in run.of("retrieval-failure"):
        if learned.get(r["goal"], -1) < r["cycle"]:
            out.append(f"no skill for {r['goal']} ({r['where']}) since cycle {r['cycle']}")
    return out


def goal_shortfalls(run: Run) -> list[str]:
    """Each goal below the threshold at the end, with how its veracity was moving."""
    threshold = run.threshold
    last = run.cycles[run.last]
    if threshold is None or "goals" not in last:
        return []
    out = []
    cycles = sorted(run.cycles)
    for k, g in enumerate(last["goals"]):
        v = g["veracity"]
        if v >= threshold:
            continue
        series = [run.cycles[c]["goals"][k]["veracity"] for c in cycles if len(run.cycles[c].get("goals", [])) > k]
        text = f"goal {g['goal']} at {v:.3f} < threshold {threshold:g}"
        n = len(series)
        recent, before = series[-1] - series[n // 2], series[n // 2] - series[0]
        if 0.0 < threshold - v <= CREEP and recent > 0.0 and before > 0.0 and recent < before:
            text += (
                ": it still rises, ever more slowly (a proportional approach slows as it nears); "
                f"consider a lower :threshold in the scenario (it reached {v:.3f}) or a higher :max-cycles"
            )
        elif abs(series[-1] - series[max(0, n - 50)]) < 1e-4:
            text += f"; it has not moved in the last {min(50, n)} cycles"
        out.append(text)
    return out


# ---------------------------------------------------------------- one cycle


def cycle_lines(run: Run, cycle: int) -> list[str]:
    rec = run.cycles[cycle]
    threshold = run.threshold
    out = [f"cycle {cycle}"]
    goals = rec.get("goals")
    if goals:
        out.append("goals")
        for g in goals:
            mark = (
                ""
                if threshold is None
                else (f" ≥ {threshold:g}" if g["veracity"] >= threshold else f" < {threshold:g}")
            )
            out.append(f"  {g['goal']}  {g['veracity']:.3f}{mark}")
    out.append("beliefs (veracity, utility)")
    beliefs = rec.get("beliefs", [])
    quiet = [b for b in beliefs if not b["veracity"] and not b.get("utility")]
    for b in beliefs:
        if b in quiet and len(quiet) > ZERO_SHOWN:
            continue
        u = b.get("utility", 0.0)
        out.append(f"  {b['belief']}  {b['veracity']:.3f}" + (f"  utility {u:+.3g}" if u else ""))
    if len(quiet) > ZERO_SHOWN:
        out.append(f"  and {len(quiet)} more at veracity 0 with no utility")
    plan = run.plans.get(cycle)
    happened = [r for r in run.records if r.get("cycle") == cycle and r["type"] in EVENTS]
    if happened:
        out.append("events")
        for r in happened:
            (label, _style), rest = story(r)
            out.append(f"  {label}{rest}")
    out.append("intentions")
    for r in run.of("intention-started", cycle):
        out.append(f"  started {r['intention']}: {r['reason']}")
    for r in run.of("intention-stopped", cycle):
        out.append(f"  stopped {r['intention']}: {r['reason']}")
    running = rec.get("intentions", [])
    out.append("  running: " + (" ".join(running) or "none"))
    affordances = rec.get("affordances", {})
    waiting = [i for i in affordances if i not in running]
    for i in waiting:
        out.append(f"  waiting: {i} (affordance {affordances[i]:.3f}: an intention whose affordance is 0 does not run)")
    if plan is None:
        out.append("")
        if run.level == "cycles":
            out.append(
                "the goal tree, motion-plan candidates and who set each control are in traces written with "
                "--trace-level plans"
            )
        else:
            out.append("no plan at this cycle (the run ended before planning)")
        out += control_lines(rec, None)
        return out
    out.append("goal tree (task plan, §3.3)")
    out += ["  " + line for line in tree_lines(plan["tree"], plan["threshold"])]
    if plan.get("maintenance"):
        out.append("maintenance subgoals (motion planning)")
        out += ["  " + line for line in tree_lines(plan["maintenance"], plan["threshold"])]
    searches = [p for c, p in run.plans.items() if c <= cycle and p.get("mode") == "search"]
    out += candidate_lines(plan, max(searches, key=lambda p: p["cycle"]) if searches else None)
    out += control_lines(rec, plan)
    return out


def tree_lines(trees: list[dict], threshold: float, indent: int = 0) -> list[str]:
    out = []
    pad = "  " * indent
    for node in trees:
        v = node["veracity"]
        mark = " — no skill (retrieval failure)" if node.get("retrieval_failed") else ""
        state = "achieved" if v >= threshold else f"< {threshold:g}"
        out.append(f"{pad}{node['goal']}  {v:.3f} {state}{mark}")
        for opt in node.get("options", []):
            out.append(
                f"{pad}  AND {opt['intention']}  affordance {opt['affordance']:.3f}  [{opt['state']}] {opt['why']}"
            )
            out += tree_lines(opt["subgoals"], threshold, indent + 2)
    return out


MODES = {
    "task plan": "the task plan's own intentions are predicted safe, so they run",
    "kept": "the plan chosen by an earlier search is re-simulated, still predicted safe, and kept",
    "search": "the task plan is predicted to do harm, so motion planning searched intention sets",
}


def candidate_lines(plan: dict, last_search: dict | None = None) -> list[str]:
    candidates = plan.get("candidates", [])
    chosen = plan.get("chosen", [])
    if not candidates:
        return [
            "motion plan: not simulated — no belief a motive could value below zero, so the task plan's "
            "intentions run as they are",
            "  chosen: " + (" ".join(chosen) or "none"),
        ]
    mode = plan.get("mode", "search")
    out = [f"motion plan: {MODES.get(mode, mode)}"]
    if mode == "kept" and last_search is not None:
        out.append(f"  the search at cycle {last_search['cycle']} judged:")
        out += ["  " + line for line in _candidates(last_search["candidates"])]
        out.append(f"  chosen there: {' '.join(last_search['chosen'])}")
        out.append(f"  at cycle {plan['cycle']}:")
    out += _candidates(candidates)
    out.append("  chosen: " + (" ".join(chosen) or "none"))
    return out


def _candidates(candidates: list[dict]) -> list[str]:
    out = [
        f"  {len(candidates)} candidate{'s' if len(candidates) != 1 else ''} simulated "
        "(value = summed utility + the goals' final veracity; * chosen):"
    ]
    for c in candidates:
        star = "*" if c.get("chosen") else " "
        harm = c.get("negatives") or []
        danger = f"  predicts {harm[0]['belief']} at step {harm[0]['step']}" if harm else ""
        out.append(
            f"  {star} value {_num(c['value'])}  utility {_num(c['utility'])}  "
            f"[{' '.join(c['intentions']) or 'nothing'}]{danger}"
        )
    return out


def control_lines(rec: dict, plan: dict | None) -> list[str]:
    out = ["controls"]
    by_key: dict[tuple[str, str], list[str]] = {}
    for c in (plan or {}).get("contributions", []):
        by_key.setdefault((c["entity"], c["attribute"]), []).append(f"{c['intention']} {c['value']:+.4g}")
    any_control = False
    for ident, attrs in rec.get("controls", {}).items():
        for attr, v in attrs.items():
            any_control = True
            who = by_key.get((ident, attr))
            out.append(f"  {ident} ^{attr} = {v:+.4g}" + (f"  set by {', '.join(who)}" if who else ""))
    if not any_control:
        out.append("  none")
    return out


def _num(x) -> str:
    return "  n/a" if x is None else f"{x:+.3f}"
