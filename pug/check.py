"""`pug check`: load files and validate their knowledge, reporting every error."""

from __future__ import annotations

from pug.errors import PugError, PugErrors
from pug.syntax.loader import Loader


def check_files(files) -> tuple[list[PugError], dict[str, str]]:
    errors: list[PugError] = []
    sources: dict[str, str] = {}
    for name in files:
        loader = Loader()
        loader.load(name)
        errors.extend(loader.errors)
        sources.update(loader.kb.sources)
    return errors, sources


def check_or_raise(files) -> None:
    errors, _ = check_files(files)
    if errors:
        raise PugErrors(errors)
