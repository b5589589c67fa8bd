"""`pug fmt`: rewrite .pug files in the printer's canonical layout, keeping comments.

Only files that read and build without error are rewritten (a file `pug check` would
reject for its *meaning* is still formatted). Before a file is written the new text is
read back and compared with the old: the same S-expressions and the same comments, or
nothing is written. Writes are atomic: a temporary file in the same folder, renamed
over the original.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from pug.errors import PugError, PugErrors, Span
from pug.syntax.loader import read_module
from pug.syntax.printer import format_source
from pug.syntax.reader import read
from pug.syntax.sexpr import Atom


def format_text(text: str, file: str) -> str:
    """The canonical layout of `text` (raises PugError on a syntax error)."""
    items, comments = read(text, file)
    return format_source(items, comments)


def format_files(files, *, check_only: bool = False, changes: dict | None = None) -> list[str]:
    """Format each file; returns those that changed (or would), and puts their old and
    new text in `changes` when given. Raises PugErrors with every error found, after
    formatting the files that had none."""
    errors: list[PugError] = []
    changed: list[str] = []
    for name in files:
        result = read_module(name)
        if result.errors:
            errors.extend(result.errors)
            continue
        text = result.text
        new = format_text(text, name)
        if new == text:
            continue
        _same_content(text, new, name)
        changed.append(name)
        if changes is not None:
            changes[name] = (text, new)
        if not check_only:
            try:
                write_atomic(Path(name), new)
            except OSError as exc:
                errors.append(PugError(Span(name, 1, 1), f"cannot write file: {exc.strerror or exc}"))
    if errors:
        raise PugErrors(errors)
    return changed


def _shape(items) -> list:
    return [(i.kind, i.text) if isinstance(i, Atom) else _shape(i.items) for i in items]


def _same_content(old: str, new: str, name: str) -> None:
    """Formatting changes layout only; anything else is a bug, and the file is left alone."""
    old_items, old_comments = read(old, name)
    new_items, new_comments = read(new, name)
    same_comments = sorted(c.text for c in old_comments) == sorted(c.text for c in new_comments)
    if _shape(old_items) != _shape(new_items) or not same_comments:
        raise RuntimeError(f"pug fmt would change the content of {name}, not only its layout (a bug in pug)")


def write_atomic(path: Path, text: str) -> None:
    """Write via a temporary file in the same folder, then rename over the target
    (keeping the target's permissions)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or Path("."))
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        if path.exists():
            os.chmod(tmp, path.stat().st_mode & 0o777)
        else:  # mkstemp makes files private; a new file gets the usual permissions
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
