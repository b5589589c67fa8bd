"""The `pug` command (CONTRACT §2): run, learn, check, fmt, sweep, explain, view.

User errors are printed as FILE:LINE:COL: error: ... with the source line and a caret,
and exit with status 2. Console output goes through pug.report, configured here.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import click

from pug.errors import PugError, PugErrors
from pug.resources import bundled_names, resolve

EXIT_OK, EXIT_NOT_ACHIEVED, EXIT_USAGE = 0, 1, 2


def user_errors(fn):
    """Turn PugError(s) into positioned messages on stderr and exit status 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except PugError as exc:  # PugErrors (several at once) is one too
            click.echo(exc.render(), err=True)
            sys.exit(EXIT_USAGE)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="pug")
def main() -> None:
    """pug: the PUG/L cognitive architecture (Langley & Ménager)."""


def _run_options(fn):
    options = [
        click.option(
            "--trace", "trace_path", type=click.Path(dir_okay=False), help="Write the run trace (JSON lines)."
        ),
        click.option("--plot", "plot_path", type=click.Path(dir_okay=False), help="Draw the run (.png or .svg)."),
        click.option("--kb", "kb_paths", multiple=True, type=click.Path(), help="Extra knowledge (repeatable)."),
        click.option("--no-learn", is_flag=True, help="Do not learn; a missing skill is a retrieval failure only."),
        click.option("--max-cycles", type=click.IntRange(min=1), help="Stop after N cycles."),
        click.option(
            "--scenario",
            "scenario_name",
            metavar="NAME",
            expose_value=False,  # read by _execute from the context, like --trace-level
            callback=lambda ctx, _param, value: ctx.meta.__setitem__("pug.scenario", value),
            help="The scenario to run, when the file holds several.",
        ),
        click.option("-q", "--quiet", is_flag=True, help="Print nothing but errors."),
        click.option(
            "-v", "--verbose", count=True, help="-v: intentions and controls each cycle; -vv: also beliefs and plans."
        ),
        click.option(
            "--trace-level",
            type=click.Choice(["cycles", "plans", "simulation"]),
            default="cycles",
            show_default=True,
            expose_value=False,  # read by _execute from the context: run and learn keep their signatures
            callback=lambda ctx, _param, value: ctx.meta.__setitem__("pug.trace_level", value),
            help="plans: also each cycle's goal tree and motion-plan candidates; simulation: also simulated states.",
        ),
    ]
    for option in reversed(options):
        fn = option(fn)
    return fn


BUNDLED = (("kb", "kb", ""), ("scenario", "scenarios", ""), ("family", "scenarios", "families"))  # kind, folder


def _execute(
    scenario,
    kb_paths,
    trace_path,
    plot_path,
    no_learn,
    max_cycles,
    quiet,
    verbose,
    story_to=None,
    on_fault=None,
    before_run=None,
):
    from pug.report import Reporter, make_console
    from pug.session import DEFAULT_SCENARIO, bundled, make_session

    path = resolve(scenario, "scenarios") if scenario is not None else str(bundled("scenarios/" + DEFAULT_SCENARIO))
    kb_paths = tuple(resolve(k, "kb") for k in kb_paths)  # `--kb rover-skills` names a bundled file
    scenario_name = click.get_current_context().meta.get("pug.scenario")
    if plot_path:
        from pug.plot import check_plot_path

        check_plot_path(plot_path)  # a bad --plot is reported before the run, not after
    from collections import deque

    from pug.diagnose import WINDOW, drift_balance
    from pug.events import Bus, Recorder
    from pug.trace import Trace

    level = click.get_current_context().meta.get("pug.trace_level", "cycles")
    bus = Bus()
    reporter = Reporter(quiet=quiet, verbose=verbose, console=make_console(story_to) if story_to else None)
    reporter.subscribe(bus)
    history = None
    if plot_path:
        from pug.plot import PLOTTED

        history = Recorder(drop=("beliefs",))
        bus.subscribe(history, PLOTTED)
    trace = Trace.open(trace_path, level) if trace_path else None
    try:
        if trace is not None:
            trace.subscribe(bus)
        session = make_session(
            path, kb_paths, learn=not no_learn, max_cycles=max_cycles, bus=bus, scenario_name=scenario_name
        )
        if before_run is not None:  # e.g. learn's refusal of its -o, once what the run loads is known
            before_run(session)
        last: deque = deque(maxlen=WINDOW)  # the run's last cycles, for the diagnosis after it
        try:
            while session.agent.result is None:
                last.append(session.agent.step())
            result = session.agent.result
        except PugError as exc:  # a fault in an expression: point at text the user can read
            from pug.learn.output import locate_fault

            raise locate_fault(exc, session.kb, on_fault(session) if on_fault else None) from None
    finally:
        if trace is not None:
            trace.close()
    reporter.summary(session, result)
    for line in drift_balance(session.agent, last):
        reporter.say(line)
    if plot_path:
        from pug.plot import plot_run

        plot_run(session, plot_path, records=history.records)
    return session, result


@main.command()
@click.argument("scenario", required=False, type=click.Path())
@_run_options
@user_errors
def run(scenario, kb_paths, trace_path, plot_path, no_learn, max_cycles, quiet, verbose) -> None:
    """Run SCENARIO: a .pug file or the name of a bundled scenario (`pug list`);
    default: the bundled obstacle demo, paper §5.4.

    \b
    Exit status: 0 every goal achieved; 1 not achieved (cycle limit, fuel, stuck);
    2 bad input or usage.
    """
    _session, result = _execute(scenario, kb_paths, trace_path, plot_path, no_learn, max_cycles, quiet, verbose)
    sys.exit(EXIT_OK if result.achieved else EXIT_NOT_ACHIEVED)


@main.command()
@click.argument("scenario", type=click.Path())
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Write learned knowledge here (atomically).")
@click.option(
    "--force",
    is_flag=True,
    help="Write OUTPUT even if it holds hand-written knowledge: merge into it when it "
    "is loaded (--kb, or the scenario itself), else replace it.",
)
@_run_options
@user_errors
def learn(scenario, output, force, kb_paths, trace_path, plot_path, no_learn, max_cycles, quiet, verbose) -> None:
    """Run SCENARIO (a .pug file or a bundled scenario's name) with learning on; print
    everything learned as .pug, or write it to OUTPUT.

    \b
    Exit status: 0 every goal achieved; 1 not achieved (cycle limit, fuel, stuck);
    2 bad input or usage.
    """
    from pug.learn import learned_source, write_learned
    from pug.learn.output import refuse_unwritten

    if no_learn:
        raise click.UsageError("pug learn always learns; to run without learning, use pug run --no-learn")
    if output and not Path(output).resolve().parent.is_dir():  # before the run, not after it
        raise PugError(None, f"cannot write {output}: no such directory {Path(output).parent}")
    # without -o, stdout holds only the learned .pug text: the story goes to stderr
    story = None if output else sys.stderr

    def keep_learned(session):
        """On a fault, the knowledge learned so far is written, so the error can point into it."""
        try:
            return (output, *write_learned(session, Path(output), force=force))
        except PugError:
            return None  # e.g. a hand-written OUTPUT: left alone, the fault shown with its own text

    fault = keep_learned if output else None
    check = (lambda session: refuse_unwritten(session, Path(output), force=force)) if output else None
    session, result = _execute(
        scenario,
        kb_paths,
        trace_path,
        plot_path,
        False,
        max_cycles,
        quiet,
        verbose,
        story,
        on_fault=fault,
        before_run=check,
    )
    if output:
        write_learned(session, Path(output), force=force)
        skills, concepts = len(result.learned_skills), len(result.learned_concepts)
        if not quiet:
            click.echo(f"wrote {_count(skills, 'skill')} and {_count(concepts, 'concept')} to {output}")
    else:
        click.echo(learned_source(session, None), nl=False)
    sys.exit(EXIT_OK if result.achieved else EXIT_NOT_ACHIEVED)


@main.command()
@click.argument("files", nargs=-1, required=True, type=click.Path())
@click.option("--each", is_flag=True, help="Check every file on its own (e.g. a folder of separate domains).")
@user_errors
def check(files, each) -> None:
    """Parse and validate FILES (with their includes) loaded together as one knowledge
    base, as `pug run SCENARIO --kb FILE` loads them; report every error found.

    \b
    Exit status: 0 no errors (warnings leave it 0), 2 errors.
    """
    from pug.check import check_files

    files = [_bundled_or_path(f) for f in files]
    warnings: list[PugError] = []
    errors, sources = check_files(files, warnings, each=each)
    found = sorted(errors + warnings, key=lambda e: (e.span.file, e.span.line, e.span.column) if e.span else ("", 0, 0))
    if found:
        click.echo(PugErrors(found).render(sources), err=True)
    counts = [_count(len(errors), "error")] if errors else []
    counts += [_count(len(warnings), "warning")] if warnings else []
    if errors:
        click.echo(", ".join(counts), err=True)
        if not each and len(set(files)) > 1 and any(e.message.startswith("duplicate ") for e in errors):
            click.echo("(the files are checked together, as run --kb loads them; --each checks each alone)", err=True)
        sys.exit(EXIT_USAGE)
    what = _count(len(files), "file")
    click.echo(f"checked {what}: no errors" + (f", {counts[0]}" if counts else ""))


def _bundled_or_path(name: str) -> str:
    """A path, or a bundled scenario's or knowledge file's name (`pug check approach`)."""
    try:
        return resolve(name, "scenarios")  # a scenario first: it includes its knowledge
    except PugError:
        return resolve(name, "kb")  # else the error lists the bundled knowledge files


def _count(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


@main.command()
@click.argument("files", nargs=-1, required=True, type=click.Path())
@click.option("--check", "check_only", is_flag=True, help="Report files that would change; write nothing.")
@user_errors
def fmt(files, check_only) -> None:
    """Rewrite FILES in canonical layout (--check: show the changes, write nothing).

    \b
    Exit status: 0 nothing to change (or rewritten); 1 with --check, some file would
    change; 2 errors (a file that does not read is left alone).
    """
    import difflib

    from pug.fmt import format_files

    diffs: dict[str, tuple[str, str]] = {}
    changed = format_files(files, check_only=check_only, changes=diffs)
    if check_only:
        for name in changed:
            old, new = diffs[name]
            click.echo("".join(difflib.unified_diff(old.splitlines(True), new.splitlines(True), name, name)), nl=False)
            click.echo(f"would reformat {name}", err=True)
    else:
        for name in changed:
            click.echo(f"reformatted {name}")
    unchanged = len(files) - len(changed)
    if unchanged:
        click.echo(f"{_count(unchanged, 'file')} already formatted", err=check_only and bool(changed))
    if check_only and changed:
        sys.exit(EXIT_NOT_ACHIEVED)


@main.command()
@click.argument("family", type=click.Path())
@click.option("--n", "count", type=click.IntRange(min=1), default=100, show_default=True, help="Instances to run.")
@click.option("--seed", type=int, default=0, show_default=True, help="Instance k uses seed SEED + k.")
@click.option("--workers", type=click.IntRange(min=1), default=None, help="Local processes [default: all cores].")
@click.option("--scheduler", help="Run on a dask.distributed cluster at this address.")
@click.option("-o", "--output", type=click.Path(file_okay=False), help="Write results and failing instances here.")
@click.option("--kb", "kb_paths", multiple=True, type=click.Path(), help="Extra knowledge (repeatable).")
@click.option("--no-learn", is_flag=True, help="Do not learn (use the knowledge as given).")
@click.option("--max-cycles", type=click.IntRange(min=1), help="Cycle limit per instance.")
@click.option(
    "--resume",
    is_flag=True,
    help="Keep the rows a stopped sweep of the same family and options left in -o DIR; run the rest.",
)
@click.option("-q", "--quiet", is_flag=True, help="Print nothing but errors.")
@user_errors
def sweep(family, count, seed, workers, scheduler, output, kb_paths, no_learn, max_cycles, resume, quiet) -> None:
    """Run N instances of FAMILY (a .pug file or a bundled family's name), each learning
    from scratch, and report the outcomes.

    \b
    Exit status: 0 every instance achieved its goals without collisions; 1 some did not;
    2 bad input or usage.
    """
    import os
    import signal

    family = resolve(family, "scenarios", "families")

    from rich.console import Console
    from rich.table import Table

    from pug import sweep as sweeping

    if output:  # before the run, not after every instance has run
        try:
            Path(output).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise PugError(None, f"cannot write results to {output}: {e.strerror}") from None
    if resume and not output:
        raise click.UsageError("--resume needs -o DIR, the folder of the sweep to resume")
    spec = sweeping.Spec(str(family), tuple(resolve(k, "kb") for k in kb_paths), seed, not no_learn, max_cycles)
    workers = workers or os.cpu_count() or 1
    console = Console(highlight=False)
    kept = sweeping.resumed(spec, Path(output)) if resume else []
    beyond = [r["instance"] for r in kept if r["instance"] >= count]
    if beyond:  # rewriting results.jsonl for --n instances would drop them
        raise click.UsageError(
            f"{Path(output) / 'results.jsonl'} holds instances up to {max(beyond)}: resume with --n {max(beyond) + 1}"
            " or more, or write to another folder"
        )
    if output:
        sweeping.write_record(spec, Path(output))
    log = sweeping.RowLog(Path(output), kept) if output else None

    def terminated(_signum, _frame):
        raise sweeping.Terminated

    previous = signal.signal(signal.SIGTERM, terminated)
    try:
        with _SweepProgress(f"sweep {Path(family).name}", count, quiet, kept) as progress:

            def done(got: list[dict]) -> None:
                if log is not None:
                    log.add(got)
                progress(got)

            rows = sweeping.sweep(spec, count, workers=workers, scheduler=scheduler, progress=done, finished=kept)
    except sweeping.Stopped as stop:
        if log is not None:
            log.close()
            sweeping.write_results(spec, stop.rows, Path(output))
        kept = f"; their rows are in {Path(output) / 'results.csv'}" if output else " (no -o: nothing kept)"
        click.echo(
            f"pug: sweep stopped by {stop.signal_name} after {len(stop.rows)} of {count} instances{kept}", err=True
        )
        sys.exit(128 + (signal.SIGINT if stop.signal_name == "SIGINT" else signal.SIGTERM))
    finally:
        signal.signal(signal.SIGTERM, previous)
        if log is not None:
            log.close()
    stats = sweeping.summary(rows)
    written = sweeping.write_results(spec, rows, Path(output)) if output else []
    if not quiet:
        table = Table(title=f"sweep of {Path(family).name}: {count} instances from seed {seed}")
        table.add_column("what")
        table.add_column("value", justify="right")
        table.add_row("achieved", f"{stats['achieved']} / {stats['instances']} ({100 * stats['rate']:.1f}%)")
        table.add_row("instances with collisions", str(stats["with_collisions"]))
        table.add_row("mean cycles", f"{stats['mean_cycles']:.1f}")
        table.add_row("mean learned skills", f"{stats['mean_learned_skills']:.2f}")
        gaps = stats["clearance"]
        if gaps["instances"]:
            share = 100 * gaps["at_least_margin"] / gaps["instances"]
            table.add_row(
                "closest approach (min / 1% / median)", f"{gaps['min']:.4f} / {gaps['p01']:.4f} / {gaps['median']:.4f}"
            )
            table.add_row(
                f"instances keeping ≥ {sweeping.MARGIN} clear",
                f"{gaps['at_least_margin']} / {gaps['instances']} ({share:.1f}%)",
            )
        if stats["causes"]:
            table.add_row("failures by cause", "; ".join(f"{k}: {n}" for k, n in stats["causes"].items()))
        table.add_row("cpu seconds (instances' wall seconds)", f"{stats['cpu_s']:.1f} ({stats['wall_s']:.1f})")
        table.add_row(
            "slowest instance (cpu)",
            f"seed {stats['slowest']}: {stats['slowest_cpu_s']:.1f} s (median {stats['median_cpu_s']:.2f} s)",
        )
        if output:
            table.add_row("results", str(Path(output) / "results.csv"))
            table.add_row("failing instances", f"{len(written)} in {Path(output) / 'failures'}" if written else "none")
        console.print(table)
    sys.exit(EXIT_OK if stats["achieved"] == stats["instances"] and not stats["with_collisions"] else EXIT_NOT_ACHIEVED)


class _SweepProgress:
    """A sweep's progress on stderr, leaving stdout to the results table: a live bar on
    a terminal, else one plain line a chunk (a log file gets lines, not bar redraws)."""

    def __init__(self, what: str, total: int, quiet: bool, kept: list[dict] | None = None) -> None:
        """`kept`: the rows a resumed sweep already has (counted from the start)."""
        import time

        kept = kept or []
        self.what, self.total, self.quiet = what, total, quiet
        self.done = len(kept)
        self.achieved = sum(1 for r in kept if r["achieved"])
        self.collided = sum(1 for r in kept if r["collisions"])
        self.start = time.perf_counter()
        self.bar = None
        if not quiet and sys.stderr.isatty():
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
            self.bar = Progress(*columns, console=Console(stderr=True, highlight=False))
            self.task = self.bar.add_task(what, total=total, completed=self.done)

    def __enter__(self):
        if self.bar is not None:
            self.bar.start()
        return self

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.stop()

    def __call__(self, rows: list[dict]) -> None:
        import time

        self.done += len(rows)
        self.achieved += sum(1 for r in rows if r["achieved"])
        self.collided += sum(1 for r in rows if r["collisions"])
        if self.bar is not None:
            self.bar.advance(self.task, len(rows))
        elif not self.quiet:
            elapsed = time.perf_counter() - self.start
            click.echo(
                f"{self.what}: {self.done}/{self.total} instances, {self.achieved} achieved, "
                f"{self.collided} with collisions, {elapsed:.1f} s",
                err=True,
            )


@main.command(name="list")
@click.option("--paths", is_flag=True, help="Give each file's include name (pug:...) and path, not its description.")
def list_bundled(paths) -> None:
    """The bundled knowledge bases, scenarios and families, a line each: the name (as
    `pug run approach`, `--kb rover-skills` or `pug sweep obstacles` take it), what it
    is (kb, scenario or family), and what it holds (--paths: where it is).

    \b
    Exit status: 0.
    """
    from pug.resources import bundled, stable_name

    for kind, folder, sub in BUNDLED:
        where = f"{folder}/{sub}" if sub else folder
        for name in bundled_names(folder, sub):
            path = bundled(f"{where}/{name}.pug")
            about = f"{stable_name(path)}  {path}" if paths else _summary(path)
            click.echo(f"{name:<20} {kind:<9} {about}".rstrip())


def _summary(path: Path, width: int = 76) -> str:
    """A bundled file's opening comment, its first sentence: what the file is."""
    words = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.startswith(";"):
            break
        words.append(line.lstrip(";").strip())
    text = " ".join(w for w in words if w)
    end = text.find(". ")
    text = text if end < 0 else text[: end + 1]
    return text if len(text) <= width else text[: width - 1].rstrip() + "…"


@main.command()
@click.argument("trace", type=click.Path())
@click.option("--cycle", type=click.IntRange(min=0), help="Explain this cycle.")
@click.option("--at-stop", is_flag=True, help="Explain why the run stopped (the default).")
@user_errors
def explain(trace, cycle, at_stop) -> None:
    """Beliefs, goal tree, intentions and why, motion-plan candidates, controls; at a stop, its cause.

    \b
    Exit status: 0; 2 bad input (a trace that cannot be read, a cycle it lacks).
    """
    from pug.explain import explain_file

    if cycle is not None and at_stop:
        raise click.UsageError("give --cycle N or --at-stop, not both")
    for line in explain_file(trace, cycle=cycle):
        click.echo(line)


@main.command()
@click.argument("trace", type=click.Path())
@click.option("-o", "--output", type=click.Path(), required=True, help="The HTML file to write.")
@user_errors
def view(trace, output) -> None:
    """Write one self-contained HTML page to scrub through the run in TRACE.

    \b
    Exit status: 0; 2 bad input (a trace that cannot be read, an output path that cannot be written).
    """
    from pug.view import write_view

    write_view(trace, output)


if __name__ == "__main__":
    main()
