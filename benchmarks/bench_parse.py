"""Benchmark: parse + load + check of a generated 5,000-structure .pug file.

    python benchmarks/bench_parse.py [--structures N] [--repeat R] [--keep FILE]

The file holds groups of five structures modelled on the rover domain (kb/rover.pug and
Table 2 of the paper), each with unique names: a concept like robot-at, an affordance
concept like affords-move-to, a skill like move-to, a process like move-wrt-object and
a motive like robot-at's. The run times the same path as `pug check FILE` (reading,
building the AST, loading the knowledge base, semantic checks) and prints the seconds;
the target is under 2 s (and under 0.1 s for 100 structures). It prints the CPU time as well,
which a busy machine does not inflate. Each repeat runs in a fresh process, so every figure includes
building the Lark parser from the grammar, as a `pug check` run does.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HEADER = """\
(control robot ^move-rate :max 0.1)
(control robot ^turn-rate :max 5.0)

(function *dd (?d ?a ?m)
  (- (sqrt (max 0.0 (+ (* ?d ?d) (* ?m ?m) (* -2.0 ?d ?m (cosd ?a))))) ?d))

(function *da (?d ?a ?m)
  (- (atan2d (* ?d (sind ?a)) (- (* ?d (cosd ?a)) ?m)) ?a))
"""

GROUP = """
(concept (robot-at-{i} ^id (?r ?o) ^distance ?d)
  :elements ((robot ^id ?r ^radius ?rr)
             (object ^id ?o ^type target ^distance ?d ^radius ?or))
  :binds ((?b (- ?d (+ ?rr ?or))))
  :veracity (cond ((> ?b {far}) 0.0) ((<= ?b 0.0) 1.0) (t (/ (- {far} ?b) {far}))))

(concept (affords-move-to-{i} ^id (?r ?o))
  :elements ((robot ^id ?r) (object ^id ?o ^distance ?d ^angle ?a))
  :binds ((?u (- 0.0 (*dd ?d ?a 0.1))))
  :veracity (cond ((<= ?u 0.0) 0.0) ((>= ?u 0.1) 1.0) (t (/ ?u 0.1))))

(skill (move-to-{i} ?r ?o)
  :elements ((robot ^id ?r) (object ^id ?o))
  :conditions ((affords-move-to-{i} ^id (?r ?o)))
  :control ((robot ^id ?r ^move-rate +))
  :target (robot-at-{i} ^id (?r ?o)))

(process (move-wrt-object-{i} ?r ?o)
  :elements ((robot ^id ?r ^move-rate ?m) (object ^id ?o ^distance ?d ^angle ?a))
  :changes ((object ^id ?o ^distance (*dd ?d ?a ?m) ^angle (*da ?d ?a ?m))))

(motive (robot-at-{i} ^id (?r ?o))
  :conditions ((robot ^id ?r ^radius ?rr)
               (object ^id ?o ^type target ^distance ?d ^radius ?or))
  :function (cond ((< ?d (+ ?rr ?or 0.25)) 10.0) (t 0.0))
  :type achievement)
"""


def generate(structures: int) -> str:
    groups = -(-structures // 5)
    return HEADER + "".join(GROUP.format(i=i, far=f"{5.0 + i % 7:.1f}") for i in range(groups))


def measure(path: str) -> dict:
    """One parse + load + check of `path`, timed in parts (run in a fresh process)."""
    t0 = time.perf_counter()
    from pug.check import Checker
    from pug.syntax.loader import Loader
    from pug.syntax.reader import parser

    t1 = time.perf_counter()
    c1 = time.process_time()
    parser()  # the Lark parser, built once per process (its analysis cached by Lark)
    t2 = time.perf_counter()
    loader = Loader()
    loader.load(path)
    t3 = time.perf_counter()
    errors = loader.errors + Checker(loader.kb, loader.modules).run()
    t4 = time.perf_counter()
    c4 = time.process_time()
    kb = loader.kb
    return {
        "import": t1 - t0,
        "grammar": t2 - t1,
        "load": t3 - t2,
        "check": t4 - t3,
        "total": t4 - t1,
        "cpu": c4 - c1,
        "errors": len(errors),
        "forms": len(kb.concepts) + len(kb.skills) + len(kb.processes) + len(kb.motives),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--structures", type=int, default=5000)
    parser.add_argument("--repeat", type=int, default=3, help="runs, each in a fresh process (best is reported)")
    parser.add_argument("--keep", help="also write the generated file here")
    parser.add_argument("--measure", help=argparse.SUPPRESS)  # internal: time one file, print JSON
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure(args.measure)))
        return
    text = generate(args.structures)
    if args.keep:
        Path(args.keep).write_text(text, encoding="utf-8")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.pug"
        path.write_text(text, encoding="utf-8")
        runs = []
        for _ in range(max(1, args.repeat)):
            out = subprocess.run(
                [sys.executable, __file__, "--measure", str(path)], capture_output=True, text=True, check=True
            )
            runs.append(json.loads(out.stdout))
    best = min(runs, key=lambda r: r["total"])
    if best["errors"]:
        sys.exit(f"the generated file has {best['errors']} errors; the benchmark is broken")
    size = len(text.encode("utf-8"))
    print(f"{best['forms']} structures, {size / 1e6:.2f} MB, {text.count(chr(10))} lines")
    print(
        f"grammar {best['grammar']:.3f} s + load (read, build, knowledge base) {best['load']:.3f} s"
        f" + check {best['check']:.3f} s"
    )
    print(f"parse + load + check: {best['total']:.2f} s (best of {len(runs)}; target < 2 s)")
    # on a shared machine the wall time includes waiting for a core; CPU time does not
    print(f"CPU time of the same: {best['cpu']:.2f} s")


if __name__ == "__main__":
    main()
