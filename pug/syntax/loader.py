"""The loader: files -> one KnowledgeBase, following `include` relative to each file
(or to pug's own files, for a stable name such as ``pug:kb/rover.pug``).

Include cycles, missing files and duplicate definitions are user errors; every error
found across all files is collected. A form with an error is left out and the rest of
its file still loaded, so `pug check` can go on to validate what remains; `load` and
`parse_file` raise everything found together as `PugErrors`.
"""

from __future__ import annotations

import gc
import os
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from pug.errors import PugError, PugErrors, Span
from pug.memory import KnowledgeBase
from pug.resources import locate
from pug.syntax import ast
from pug.syntax.builder import Builder, form_name
from pug.syntax.reader import decode, read_all

BIG = 200_000  # characters: above this, reading pauses the cyclic garbage collector


@contextmanager
def no_gc(size: int):
    """Reading a big file allocates hundreds of thousands of small objects, none in a
    reference cycle, and the cyclic collector would rescan them all many times over (it
    doubles the time of a 5,000-form file). For big inputs, pause it while reading and
    then freeze what exists (gc.freeze: long-lived knowledge is never rescanned; plain
    reference counting still frees it)."""
    if size < BIG or not gc.isenabled():
        yield
        return
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        gc.enable()


@dataclass
class FileResult:
    """One file read and built: its module (the forms without errors), its text, the
    errors found, and the (kind, name) of forms left out because of an error."""

    module: ast.Module | None
    text: str | None
    errors: list[PugError] = field(default_factory=list)
    broken: set[tuple[str, str]] = field(default_factory=set)


def read_module(path: str | Path, display: str | None = None) -> FileResult:
    """Read and build one file (no includes followed), collecting every error."""
    name = display or str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        # a file that cannot be read is reported at its start, as FILE:1:1 (CONTRACT §2)
        return FileResult(None, None, [PugError(Span(name, 1, 1), f"cannot read file: {exc.strerror or exc}")])
    try:
        text = decode(data, name)
    except PugError as exc:
        return FileResult(None, None, [exc])
    return build_text(text, name)


def build_text(text: str, file: str) -> FileResult:
    with no_gc(len(text)):
        result = read_all(text, file)
        builder = Builder(file, text)
        module = builder.module(result.items)
    broken = set(builder.broken)
    for node in result.dropped:
        name = form_name(node)
        if name is not None:
            broken.add(name)
    errors = sorted(result.errors + builder.errors, key=_position)
    return FileResult(module, text, errors, broken)


def _position(e: PugError) -> tuple[int, int]:
    return (e.span.line, e.span.column) if e.span else (0, 0)


def parse_file(path: str | Path, display: str | None = None) -> tuple[ast.Module, str]:
    """Read and build one file (no includes followed). Raises PugErrors."""
    result = read_module(path, display)
    if result.errors:
        raise PugErrors(result.errors)
    return result.module, result.text


def parse_text(text: str, file: str = "<string>") -> ast.Module:
    result = build_text(text, file)
    if result.errors:
        raise PugErrors(result.errors)
    return result.module


def _display(path: Path) -> str:
    """A path as users see it: relative to the working directory when inside it."""
    try:
        rel = os.path.relpath(path)
    except ValueError:
        return str(path)
    return rel if not rel.startswith("..") else str(path)


class Loader:
    """Loads files and their includes into one knowledge base, collecting errors.

    After loading, `modules` holds every file's forms (those that built), `broken` the
    (kind, name) of forms left out because of an error, and `incomplete` is true when a
    whole file could not be read (so names it would define may be missing)."""

    def __init__(self, kb: KnowledgeBase | None = None) -> None:
        self.kb = kb if kb is not None else KnowledgeBase()
        self.errors: list[PugError] = []
        self.done: set[Path] = set()
        self.modules: list[ast.Module] = []
        self.broken: set[tuple[str, str]] = set()
        self.incomplete = False

    def load(self, path: str | Path, stack: tuple[Path, ...] = (), via: ast.Include | None = None) -> None:
        real = Path(path).resolve()
        if real in stack:
            chain = " -> ".join(_display(p) for p in (*stack[stack.index(real) :], real))
            self.errors.append(PugError(via.span if via else None, f"include cycle: {chain}", source=self._source(via)))
            return
        if real in self.done:
            return
        self.done.add(real)
        name = _display(real) if via is not None else str(path)
        if via is not None and not real.is_file():
            self.incomplete = True
            self.errors.append(
                PugError(
                    via.span,
                    f"included file '{via.path}' not found (looked for {name})",
                    source=self._source(via),
                )
            )
            return
        result = read_module(real, name)
        self.errors.extend(result.errors)
        self.broken |= result.broken
        if result.module is None:
            self.incomplete = True
            return
        self.kb.sources[name] = result.text
        self.kb.files.append(name)
        self.modules.append(result.module)
        # a one-file domain, holding a scenario beside its knowledge, is a knowledge file
        if any(not isinstance(f, (ast.Include, ast.Scenario, ast.Family)) for f in result.module.forms):
            self.kb.knowledge_files.append(name)
        for form in result.module.forms:
            if isinstance(form, ast.Include):
                try:
                    target = locate(form.path, real.parent)
                except ValueError as exc:  # "pug:nowhere/x.pug"
                    self.incomplete = True
                    self.errors.append(PugError(form.span, f"include '{form.path}': {exc}", source=result.text))
                    continue
                self.load(target, (*stack, real), form)
                continue
            try:
                self.kb.add(form)
            except PugError as exc:
                self.errors.append(exc)

    def _source(self, via: ast.Include | None) -> str | None:
        return self.kb.sources.get(via.span.file) if via is not None and via.span else None


def load(paths, kb: KnowledgeBase | None = None) -> KnowledgeBase:
    """Load files (and their includes) into a knowledge base; raises PugErrors."""
    loader = Loader(kb)
    for path in paths:
        loader.load(path)
    if loader.errors:
        raise PugErrors(loader.errors)
    return loader.kb
