"""Learned knowledge as .pug text: the includes it builds on and every learned form,
written atomically; a learned file named both as -o and as --kb is merged, never lost."""

from __future__ import annotations

import os
from pathlib import Path

from pug.errors import PugError, Span
from pug.syntax import ast
from pug.syntax.printer import print_form

HEADER = ";;; Knowledge learned by pug (pug learn). Edit freely; reload with --kb."


def learned_source(session, out_path: Path | None) -> str:
    """Every learned form as .pug, after includes of the knowledge it builds on."""
    kb = session.kb
    base = Path(out_path).resolve().parent if out_path is not None else Path.cwd()
    lines = [HEADER, f";;; scenario {session.scenario.name} ({session.scenario_file})", ""]
    for file in session.kb_files:
        real = Path(file).resolve()
        rel = os.path.relpath(real, base)
        # a relative include keeps a project movable; far-away files are named absolutely
        lines.append(print_form(ast.Include(rel if rel.count("..") <= 2 else str(real))))
    text = "\n".join(lines) + "\n"
    if kb.learned:
        text += "\n" + "\n\n".join(print_form(f) for f in kb.learned) + "\n"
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
