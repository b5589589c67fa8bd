"""`pug sweep`: run many instances of a scenario family, each learning from scratch,
in parallel — a local process pool by default, or a dask.distributed cluster.

Instances are numbered 0..N-1 and instance k uses the seed S + k, so every instance
(and every sweep) is reproducible and results come back in instance order whatever
the scheduling. Work goes out in chunks so per-task overhead stays small; each worker
loads the family's knowledge once and forks it for every instance.
"""

from __future__ import annotations

import csv
import functools
import hashlib
import json
import math
import multiprocessing
import signal
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from pug.errors import PugError, Span
from pug.events import PERCEIVE
from pug.resources import include_path
from pug.session import load_checked
from pug.syntax import ast
from pug.syntax.printer import print_form

COLUMNS = (
    "instance",
    "seed",
    "achieved",
    "reason",
    "cycles",
    "collisions",
    "fuel",
    "learned_skills",
    "learned_concepts",
    "min_clearance",
    "wall_s",
    "cpu_s",
)


@dataclass(frozen=True)
class Spec:
    """What every worker needs to run instances: plain data, so it pickles."""

    family_file: str
    kb_files: tuple[str, ...] = ()
    seed: int = 0
    learn: bool = True
    max_cycles: int | None = None


# ---------------------------------------------------------------- one worker

_loaded: dict[Spec, tuple] = {}  # per worker process: spec -> (kb, family, sampler, kb_files)


def _load(spec: Spec):
    if spec not in _loaded:
        from pug.expr import FunctionLibrary
        from pug.families import Sampler

        kb, modules = load_checked([spec.family_file, *spec.kb_files])
        own = [f for m in modules if m.file == spec.family_file for f in m.forms if isinstance(f, ast.Family)]
        if not own:
            raise PugError(
                Span(spec.family_file, 1, 1),
                "this file defines no (family ...)",
                source=kb.sources.get(spec.family_file),
            )
        # one-file domains too: a replay must include them
        _loaded[spec] = (kb, own[0], Sampler(own[0], FunctionLibrary(kb.functions)), kb.knowledge_files)
    return _loaded[spec]


def run_instance(spec: Spec, index: int) -> dict:
    from pug.agent import Agent
    from pug.learn import Learner
    from pug.worlds import WORLDS

    kb0, family, sampler, _files = _load(spec)
    seed = spec.seed + index
    start, start_cpu = time.perf_counter(), time.process_time()
    scenario = sampler.instance(seed)
    kb = kb0.fork()
    world = WORLDS[scenario.world](scenario, kb)
    learner = Learner(kb, scenario=scenario.name) if spec.learn else None
    agent = Agent(kb, scenario, world, learner=learner, max_cycles=spec.max_cycles)
    clearance = _Clearance(world)
    agent.bus.subscribe(lambda record: clearance(record["cycle"]), [PERCEIVE])
    result = agent.run()
    return {
        "instance": index,
        "seed": seed,
        "achieved": result.achieved,
        "reason": result.reason,
        "cycles": result.cycles,
        "collisions": result.collisions,
        "fuel": None if result.fuel is None else round(result.fuel, 6),
        "learned_skills": len(result.learned_skills),
        "learned_concepts": len(result.learned_concepts),
        "min_clearance": None if clearance.gap == math.inf else round(clearance.gap, 6),
        "wall_s": round(time.perf_counter() - start, 3),
        # a worker runs one instance at a time, so its process time is the instance's
        # CPU: unlike wall time it does not grow when neighbours share the cores
        "cpu_s": round(time.process_time() - start_cpu, 3),
    }


class _Clearance:
    """The smallest gap between any robot's and any obstacle's surfaces over a run."""

    def __init__(self, world) -> None:
        self.world = world
        self.gap = math.inf

    def __call__(self, cycle: int) -> None:
        truth = self.world.truth()
        robots = [v for v in truth.values() if "heading" in v]
        for o in truth.values():
            if o.get("type") != "obstacle":
                continue
            for r in robots:
                self.gap = min(self.gap, math.hypot(r["x"] - o["x"], r["y"] - o["y"]) - r["radius"] - o["radius"])


def run_chunk(spec: Spec, indices: list[int]) -> list[dict]:
    return [run_instance(spec, i) for i in indices]


# ---------------------------------------------------------------- the sweep


def chunks(n: int, workers: int, todo: list[int] | None = None) -> list[list[int]]:
    """The instances 0..n-1 (or just those of `todo`), about 32 chunks per worker, at
    most 25 instances each: instances vary a lot in cost (an obstacle layout can take
    50x the median), so small chunks keep the last ones from leaving a worker idle,
    while per-chunk overhead stays negligible."""
    todo = list(range(n)) if todo is None else todo
    size = max(1, min(25, math.ceil(len(todo) / max(1, workers * 32))))
    return [todo[k : k + size] for k in range(0, len(todo), size)]


class Stopped(Exception):
    """A sweep stopped by a signal (Ctrl-C, SIGTERM) before every instance ran: the rows
    of the instances that finished, in instance order."""

    def __init__(self, rows: list[dict], signal_name: str) -> None:
        super().__init__(f"stopped by {signal_name}")
        self.rows = rows
        self.signal_name = signal_name


class Terminated(BaseException):
    """Raised by the SIGTERM handler the CLI installs: a BaseException, like
    KeyboardInterrupt, so no `except Exception` inside an instance swallows it."""


def _ignore_interrupts() -> None:
    # a worker leaves Ctrl-C (sent to the whole process group) to the parent, which
    # stops the pool and keeps the rows finished so far; no worker prints a traceback
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the parent's handler: terminate() ends it quietly


def sweep(
    spec: Spec,
    n: int,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: Callable[[list[dict]], None] | None = None,
    finished: Iterable[dict] = (),
) -> list[dict]:
    """Rows for instances 0..n-1, in order; `progress` gets each chunk's rows as it
    finishes. `finished`: rows of instances run before (a resumed sweep, `resumed`),
    kept as they are; only the other instances run. Interrupted (KeyboardInterrupt,
    Terminated), it stops the workers and raises Stopped with the rows so far."""
    _load(spec)  # report a bad family here, not from inside a worker
    kept = {r["instance"]: r for r in finished if r["instance"] < n}
    parts = chunks(n, workers, [k for k in range(n) if k not in kept])
    rows: list[dict] = list(kept.values())

    def done(got: list[dict]) -> None:
        rows.extend(got)
        if progress:
            progress(got)

    try:
        if scheduler:
            _on_dask(spec, parts, scheduler, done)
        elif workers <= 1:
            for part in parts:
                done(run_chunk(spec, part))
        else:
            with multiprocessing.Pool(workers, initializer=_ignore_interrupts) as pool:
                # terminate() on leaving the block (also on an interrupt) stops every worker
                for got in pool.imap_unordered(functools.partial(run_chunk, spec), parts):
                    done(got)
    except KeyboardInterrupt:
        raise Stopped(sorted(rows, key=lambda r: r["instance"]), "SIGINT") from None
    except Terminated:
        raise Stopped(sorted(rows, key=lambda r: r["instance"]), "SIGTERM") from None
    return sorted(rows, key=lambda r: r["instance"])


def _on_dask(spec: Spec, parts, address: str, done: Callable[[list[dict]], None]) -> None:
    try:
        from dask.distributed import Client
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise PugError(None, "--scheduler needs dask.distributed: pip install 'pug[dask]'") from None
    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise PugError(None, f"cannot reach the dask scheduler at {address}: {exc}") from None
    futures = []
    try:
        futures = client.map(run_chunk, [spec] * len(parts), parts, pure=False)
        for f in dask_completed(futures):
            done(f.result())
    finally:
        client.cancel(futures)  # an interrupted sweep leaves nothing running on the cluster
        client.close()


# ---------------------------------------------------------------- output


MARGIN = 0.05  # the clearance (surface to surface) a plan should keep wherever gaps allow
RECORD = "sweep.json"  # beside results.jsonl: which sweep its rows are from (`resumed`)


def record(spec: Spec) -> dict:
    """What a sweep's rows depend on: the seed, the options, and the contents of the
    family's file and every knowledge file it loads (by SHA-256, so the same files
    under other paths, or from another directory, are the same sweep)."""
    kb, _family, _sampler, kb_files = _load(spec)
    files = dict.fromkeys([spec.family_file, *kb_files])

    def text(f: str) -> bytes:  # as loaded (the worker's cwd may have changed since)
        loaded = kb.sources.get(f)
        return loaded.encode("utf-8") if loaded is not None else Path(f).read_bytes()

    return {
        "seed": spec.seed,
        "learn": spec.learn,
        "max_cycles": spec.max_cycles,
        "knowledge": sorted(hashlib.sha256(text(f)).hexdigest() for f in files),
    }


def write_record(spec: Spec, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / RECORD).write_text(json.dumps(record(spec), indent=1) + "\n", encoding="utf-8")


def resumed(spec: Spec, out: Path) -> list[dict]:
    """The rows a sweep with the same record left in `out` (`pug sweep --resume`): every
    complete line of its results.jsonl (a sweep killed mid-write may leave the last
    one cut short) whose seed is the spec's seed plus its instance. Rows of another
    sweep, or of the same family since a knowledge file changed, are a user error:
    mixed, they would describe no one sweep."""
    results, saved = out / "results.jsonl", out / RECORD
    if not results.exists():
        return []
    if not saved.exists():
        raise PugError(
            Span(str(results), 1, 1), f"no {RECORD} beside these rows, so nothing says which sweep they are from"
        )
    try:
        old = json.loads(saved.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise PugError(Span(str(saved), 1, 1), f"not a sweep record: {e}") from None
    new = record(spec)
    differ = [k for k in new if not isinstance(old, dict) or old.get(k) != new[k]]
    if differ:
        what = ", ".join("the knowledge files' contents" if k == "knowledge" else k for k in differ)
        raise PugError(
            Span(str(saved), 1, 1),
            f"the rows here are from another sweep (not the same {what}); resume it with its own options,"
            " or write to another folder",
        )
    rows = []
    for line in results.read_text(encoding="utf-8").splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if (
            isinstance(row, dict)
            and isinstance(row.get("instance"), int)
            and row.get("seed") == spec.seed + row["instance"]
        ):
            rows.append(row)
    return rows


def _quantile(values: list[float], q: float) -> float:
    """The q-quantile of sorted values by the nearest rank (no interpolation: a real row)."""
    return values[min(len(values) - 1, max(0, math.ceil(q * len(values)) - 1))]


def cause(row: dict) -> str | None:
    """Why an instance failed, as a class to count: its stop reason without the
    particulars (which intentions cancelled), or 'collision' when it reached its goals
    but touched an obstacle on the way; None for a clean success."""
    if row["achieved"]:
        return "collision" if row["collisions"] else None
    return row["reason"].split(" — ")[0]


def summary(rows: list[dict]) -> dict:
    n = len(rows)
    achieved = sum(r["achieved"] for r in rows)
    gaps = sorted(r["min_clearance"] for r in rows if r["min_clearance"] is not None)
    cpus = sorted(r["cpu_s"] for r in rows)
    return {
        "instances": n,
        "achieved": achieved,
        "rate": achieved / n if n else 0.0,
        "collisions": sum(r["collisions"] for r in rows),
        "with_collisions": sum(1 for r in rows if r["collisions"]),
        "mean_cycles": sum(r["cycles"] for r in rows) / n if n else 0.0,
        "mean_learned_skills": sum(r["learned_skills"] for r in rows) / n if n else 0.0,
        "wall_s": sum(r["wall_s"] for r in rows),
        "cpu_s": sum(cpus),
        # the closest approach to an obstacle over each instance's run, across instances
        "clearance": {
            "instances": len(gaps),
            "min": gaps[0] if gaps else None,
            "p01": _quantile(gaps, 0.01) if gaps else None,
            "median": _quantile(gaps, 0.5) if gaps else None,
            "at_least_margin": sum(g >= MARGIN for g in gaps),
        },
        "causes": dict(sorted(Counter(c for r in rows if (c := cause(r))).items(), key=lambda kv: (-kv[1], kv[0]))),
        "median_cpu_s": _quantile(cpus, 0.5) if cpus else 0.0,
        "slowest": max(rows, key=lambda r: r["cpu_s"])["seed"] if rows else None,
        "slowest_cpu_s": cpus[-1] if cpus else 0.0,
    }


class RowLog:
    """results.jsonl filled as chunks finish (each line flushed), so the rows run so far
    outlive a sweep that is killed; `write_results` rewrites it in instance order."""

    def __init__(self, out: Path, kept: Iterable[dict] = ()) -> None:
        """`kept`: rows a resumed sweep starts from, written first."""
        out.mkdir(parents=True, exist_ok=True)
        self._fh = open(out / "results.jsonl", "w", encoding="utf-8")  # noqa: SIM115 (closed by close())
        self.add(list(kept))

    def add(self, rows: list[dict]) -> None:
        for r in rows:
            self._fh.write(json.dumps(r) + "\n")
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def write_results(spec: Spec, rows: list[dict], out: Path) -> list[Path]:
    """results.jsonl, results.csv and failures/*.pug (standalone, for pug run)."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "results.jsonl", "w", encoding="utf-8") as fh:
        for r in rows:
            fh.write(json.dumps(r) + "\n")
    with open(out / "results.csv", "w", encoding="utf-8", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    failed = [r for r in rows if not r["achieved"] or r["collisions"]]
    written = []
    if failed:
        _kb, family, sampler, kb_files = _load(spec)
        folder = out / "failures"
        folder.mkdir(exist_ok=True)
        for r in failed:
            path = folder / f"{family.name}-{r['seed']}.pug"
            path.write_text(replay_source(sampler.instance(r["seed"]), kb_files, folder, r, spec), encoding="utf-8")
            written.append(path)
    return written


def replay_source(
    scenario: ast.Scenario, kb_files: Iterable[str], folder: Path, row: dict, spec: Spec | None = None
) -> str:
    """A failed instance as a standalone scenario; its replay line carries the options
    the sweep ran it with (--no-learn, --max-cycles), so the command repeats the run."""
    options = "" if spec is None or spec.learn else " --no-learn"
    if spec is not None and spec.max_cycles:
        options += f" --max-cycles {spec.max_cycles}"
    lines = [
        f";;; A failed sweep instance (seed {row['seed']}): {row['reason']}; collisions {row['collisions']}.",
        f";;; Replay: pug run THIS-FILE{options}",
        "",
    ]
    for f in kb_files:
        lines.append(print_form(ast.Include(include_path(f, folder))))
    return "\n".join(lines) + "\n\n" + print_form(scenario) + "\n"
