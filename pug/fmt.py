"""`pug fmt`: rewrite .pug files in the printer's canonical layout, keeping comments."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from pug.errors import PugError, PugErrors
from pug.syntax.loader import parse_file
from pug.syntax.printer import format_source
from pug.syntax.reader import decode, read


def format_text(text: str, file: str) -> str:
    items, comments = read(text, file)
    return format_source(items, comments)


def format_files(files, *, check_only: bool = False) -> list[str]:
    """Format each file; returns those that changed (or would). Raises PugErrors."""
    errors: list[PugError] = []
    changed: list[str] = []
    for name in files:
        try:
            parse_file(name)  # only well-formed knowledge is rewritten
            text = decode(Path(name).read_bytes(), name)
            new = format_text(text, name)
        except PugErrors as exc:
            errors.extend(exc.errors)
            continue
        except PugError as exc:
            errors.append(exc)
            continue
        if new != text:
            changed.append(name)
            if not check_only:
                write_atomic(Path(name), new)
    if errors:
        raise PugErrors(errors)
    return changed


def write_atomic(path: Path, text: str) -> None:
    """Write via a temporary file in the same folder, then rename over the target."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or Path("."))
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        if path.exists():
            os.chmod(tmp, path.stat().st_mode & 0o777)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
