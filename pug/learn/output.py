"""Learned knowledge as .pug text: the includes it builds on and every learned form,
written atomically; a learned file named both as -o and as --kb is merged, never lost."""

from __future__ import annotations

from pathlib import Path

from pug.errors import PugError, PugErrors, Span
from pug.resources import include_path, locate, stable_name
from pug.syntax import ast
from pug.syntax.loader import parse_file
from pug.syntax.printer import print_form

HEADER = ";;; Knowledge learned by pug (pug learn). Edit freely; reload with --kb."


def learned_source(session, out_path: Path | None) -> str:
    """Every learned form as .pug text (`learned_text` without the positions)."""
    return learned_text(session, out_path)[0]


def learned_text(session, out_path: Path | None) -> tuple[str, dict[str, int]]:
    """Every learned form as .pug, after includes of the knowledge it builds on.

    Every loaded file that defines knowledge is included, whether named on the command
    line or reached through includes, and whether or not it also holds a scenario (a
    one-file domain), so the learned file checks on its own; a run that loads it again
    reads each file once (the loader follows a resolved path only once) and takes its
    scenario only from the scenario file. A bundled file is included by its stable name
    (``pug:kb/rover.pug``), any other relative to the output file's folder (the current
    directory for stdout). When the output file is itself one of the loaded files
    (``--kb L.pug -o L.pug``, or a one-file domain learned onto itself), its text is kept
    whole, comments and layout as they were, ahead of the new forms, with only the
    includes it does not already reach added: nothing it held is lost.

    Also returns where each learned form starts in the text: its own printed text's
    name (the "file" of its spans, ``learned function *T``) -> line."""
    kb = session.kb
    base = Path(out_path).resolve().parent if out_path is not None else Path.cwd()
    me = Path(out_path).resolve() if out_path is not None else None
    where = stable_name(session.scenario_file) or session.scenario_file
    kept = _loaded_text(kb, me) if me is not None else None
    reached = _reached(me) if kept is not None else set()
    includes = [
        print_form(ast.Include(include_path(real, base)))
        for real in (Path(f).resolve() for f in kb.knowledge_files)
        if real != me and real not in reached
    ]
    if kept is None:
        head = [HEADER, f";;; scenario {session.scenario.name} ({where})", "", *includes]
    elif not kb.learned:  # nothing new: the file stays as it was
        return kept, {}
    else:  # the file's own text first, then what this run learned
        head = [kept.rstrip("\n"), "", f";;; Learned by pug learn in scenario {session.scenario.name} ({where})"]
        head += includes
    parts = ["\n".join(head) + "\n"]
    starts: dict[str, int] = {}
    line = parts[0].count("\n") + 2  # after the head and one blank line
    for form in kb.learned:
        printed = print_form(form)
        if form.span is not None and form.span.file not in kb.files:  # a learned form's own text
            starts[form.span.file] = line
        parts.append(printed + "\n")
        line += printed.count("\n") + 2
    return "\n".join(parts), starts


def _loaded_text(kb, path: Path) -> str | None:
    """The text of `path` (resolved) when the run loaded it, else None."""
    return next((kb.sources[f] for f in kb.files if Path(f).resolve() == path), None)


def _reached(path: Path, seen: set[Path] | None = None) -> set[Path]:
    """Every file that `path`'s includes reach, directly or through others (resolved)."""
    seen = set() if seen is None else seen
    try:
        forms = parse_file(path)[0].forms
    except (PugError, OSError):  # it loaded once; a file that cannot be read adds nothing
        return seen
    for form in forms:
        if isinstance(form, ast.Include):
            try:
                target = locate(form.path, path.parent).resolve()
            except ValueError:
                continue
            if target not in seen:
                seen.add(target)
                _reached(target, seen)
    return seen


def refuse_unwritten(session, path: Path, *, force: bool = False) -> None:
    """Raise unless `path` may take the learned text: it is absent, pug learn wrote it,
    or `force` is set. Called once before the run, so a refusal does not cost a run, and
    again by `write_learned`."""
    path = Path(path)
    if not path.exists() or force:
        return
    try:
        head = path.read_text(encoding="utf-8", errors="replace").splitlines()[:1]
    except OSError:
        head = []
    if head != [HEADER]:
        loaded = _loaded_text(session.kb, path.resolve()) is not None
        # say what --force would do: a loaded file is merged into, never replaced
        what = (
            "refusing to write into a file that pug learn did not write (--force merges the learned "
            "forms into it, after its own text, which is kept whole)"
            if loaded
            else "refusing to overwrite a file that pug learn did not write (--force replaces it)"
        )
        raise PugError(Span(str(path), 1, 1), what)


def write_learned(session, path: Path, *, force: bool = False) -> tuple[str, dict[str, int]]:
    """Write atomically; refuse to write a file pug did not write, unless forced (then a
    file the run loaded is merged into, `learned_text`, and any other replaced).
    Returns the text written and where each learned form starts (`learned_text`)."""
    from pug.fmt import write_atomic

    path = Path(path)
    refuse_unwritten(session, path, force=force)
    text, starts = learned_text(session, path)
    try:
        write_atomic(path, text)
    except OSError as exc:
        raise PugError(None, f"cannot write {path}: {exc.strerror or exc}") from None
    return text, starts


def locate_fault(exc: PugError, kb, written: tuple[str, str, dict[str, int]] | None = None) -> PugError:
    """A run-time fault, pointed at text a user can read: inside a learned form, at the
    form in the learned file when one was written (`written`: its path, text and
    `learned_text` positions), else with the form's own printed text shown whole after
    the caret; anywhere else, with its source line."""
    if isinstance(exc, PugErrors):
        return PugErrors([locate_fault(e, kb, written) for e in exc.errors])
    span = exc.span
    if span is None:
        return exc
    source = exc.source or kb.sources.get(span.file)
    if span.file in kb.files or source is None:  # a user's file, or no text to show
        return type(exc)(span, exc.message, source=source)
    name = span.file.split(" (")[0]  # "learned function *T", without its provenance
    if written is not None and span.file in written[2]:
        path, text, starts = written
        line = starts[span.file] + span.line - 1
        end = None if span.end_line is None else starts[span.file] + span.end_line - 1
        moved = Span(path, line, span.column, end, span.end_column)
        return type(exc)(moved, f"{exc.message}, in the {name}", source=text)
    whole = "\n".join("    " + row for row in source.rstrip("\n").splitlines())
    return type(exc)(span, exc.message, source=source, note=f"  the {name}, learned in this run:\n{whole}")
