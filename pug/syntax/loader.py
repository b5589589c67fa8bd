"""The loader: files -> one KnowledgeBase, following `include` relative to each file.

Include cycles, missing files and duplicate definitions are user errors; every error
found across all files is collected and raised together as `PugErrors`.
"""

from __future__ import annotations

import os
from pathlib import Path

from pug.errors import PugError, PugErrors, Span
from pug.memory import KnowledgeBase
from pug.syntax import ast
from pug.syntax.builder import build
from pug.syntax.reader import decode, read


def parse_file(path: str | Path, display: str | None = None) -> tuple[ast.Module, str]:
    """Read and build one file (no includes followed). Raises PugErrors."""
    name = display or str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise PugErrors([PugError(Span(name, 1, 1), f"cannot read file: {exc.strerror or exc}")]) from None
    try:
        text = decode(data, name)
        items, _ = read(text, name)
    except PugError as exc:
        raise PugErrors([exc]) from None
    module, errors = build(items, name, text)
    if errors:
        raise PugErrors(errors)
    return module, text


def parse_text(text: str, file: str = "<string>") -> ast.Module:
    try:
        items, _ = read(text, file)
    except PugError as exc:
        raise PugErrors([exc]) from None
    module, errors = build(items, file, text)
    if errors:
        raise PugErrors(errors)
    return module


def _display(path: Path) -> str:
    """A path as users see it: relative to the working directory when inside it."""
    try:
        rel = os.path.relpath(path)
    except ValueError:
        return str(path)
    return rel if not rel.startswith("..") else str(path)


class Loader:
    def __init__(self, kb: KnowledgeBase | None = None) -> None:
        self.kb = kb if kb is not None else KnowledgeBase()
        self.errors: list[PugError] = []
        self.done: set[Path] = set()
        self.modules: list[ast.Module] = []

    def load(self, path: str | Path, stack: tuple[Path, ...] = (), via: ast.Include | None = None,
             ) -> None:
        real = Path(path).resolve()
        if real in stack:
            chain = " -> ".join(_display(p) for p in (*stack[stack.index(real):], real))
            self.errors.append(PugError(via.span if via else None, f"include cycle: {chain}"))
            return
        if real in self.done:
            return
        self.done.add(real)
        name = _display(real) if via is not None else str(path)
        if via is not None and not real.is_file():
            self.errors.append(PugError(via.span, f"included file '{via.path}' not found (looked for {name})",
                                        source=self.kb.sources.get(via.span.file) if via.span else None))
            return
        try:
            module, text = parse_file(real, name)
        except PugErrors as exc:
            self.errors.extend(exc.errors)
            return
        self.kb.sources[name] = text
        self.kb.files.append(name)
        self.modules.append(module)
        for form in module.forms:
            if isinstance(form, ast.Include):
                self.load(real.parent / form.path, (*stack, real), form)
                continue
            try:
                self.kb.add(form)
            except PugError as exc:
                self.errors.append(exc)


def load(paths, kb: KnowledgeBase | None = None) -> KnowledgeBase:
    """Load files (and their includes) into a knowledge base; raises PugErrors."""
    loader = Loader(kb)
    for path in paths:
        loader.load(path)
    if loader.errors:
        raise PugErrors(loader.errors)
    return loader.kb
