"""Learned knowledge as .pug text: the includes it builds on and every learned form,
written atomically; a learned file named both as -o and as --kb is merged, never lost."""

from __future__ import annotations

from pathlib import Path

from pug.errors import PugError, Span
from pug.resources import include_path, stable_name
from pug.syntax import ast
from pug.syntax.loader import parse_file
from pug.syntax.printer import print_form

HEADER = ";;; Knowledge learned by pug (pug learn). Edit freely; reload with --kb."


def learned_source(session, out_path: Path | None) -> str:
    """Every learned form as .pug, after includes of the knowledge it builds on.

    Every loaded file that defines knowledge is included, whether named on the command
    line or reached through includes, and whether or not it also holds a scenario (a
    one-file domain), so the learned file checks on its own; a run that loads it again
    reads each file once (the loader follows a resolved path only once) and takes its
    scenario only from the scenario file. A bundled file is included by its stable name
    (``pug:kb/rover.pug``), any other relative to the output file's folder (the current
    directory for stdout). When the output file is itself one of
    the loaded knowledge files (``--kb L.pug -o L.pug``), its forms are kept ahead of
    the new ones instead of being included, so nothing it held is lost."""
    kb = session.kb
    base = Path(out_path).resolve().parent if out_path is not None else Path.cwd()
    me = Path(out_path).resolve() if out_path is not None else None
    where = stable_name(session.scenario_file) or session.scenario_file
    lines = [HEADER, f";;; scenario {session.scenario.name} ({where})", ""]
    files = kb.knowledge_files
    kept: list[ast.Form] = []
    for file in files:
        real = Path(file).resolve()
        if real == me:
            kept = [f for f in parse_file(real)[0].forms if not isinstance(f, ast.Include)]
            continue
        lines.append(print_form(ast.Include(include_path(real, base))))
    text = "\n".join(lines) + "\n"
    forms = [*kept, *kb.learned]
    if forms:
        text += "\n" + "\n\n".join(print_form(f) for f in forms) + "\n"
    return text


def write_learned(session, path: Path, *, force: bool = False) -> None:
    """Write atomically; refuse to replace a file pug did not write, unless forced."""
    from pug.fmt import write_atomic

    path = Path(path)
    if path.exists() and not force:
        try:
            head = path.read_text(encoding="utf-8", errors="replace").splitlines()[:1]
        except OSError:
            head = []
        if head != [HEADER]:
            raise PugError(
                Span(str(path), 1, 1), "refusing to overwrite a file that pug learn did not write (use --force)"
            )
    try:
        write_atomic(path, learned_source(session, path))
    except OSError as exc:
        raise PugError(None, f"cannot write {path}: {exc.strerror or exc}") from None
