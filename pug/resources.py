"""The one resolver for files shipped with pug: the grammar, knowledge bases, scenarios.

In the source tree they are the top-level folders ``grammars/``, ``kb/`` and
``scenarios/``; setuptools maps them onto ``pug.grammars``, ``pug.kb`` and
``pug.scenarios`` in the wheel (pyproject ``package-dir``), so a non-editable install
finds them inside the package and an editable one (or a plain checkout) finds them at
the top of the source tree. (``importlib.resources`` is no help here: the data folders
have no ``__init__.py``, and a namespace package's files are not one real path.)

A bundled file also has a stable name, ``pug:kb/rover.pug``, that an ``include`` may
use and that written files (learned knowledge, a sweep's failing instances) use for
bundled includes: a path into site-packages breaks when the file is copied or read
from another environment, while the name resolves wherever pug is installed.
"""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path

#: the shipped folders, each a data package of its own
FOLDERS = ("grammars", "kb", "scenarios")

_PACKAGE = Path(__file__).resolve().parent

#: how an include (or a command-line argument) names a bundled file: "pug:kb/rover.pug"
SCHEME = "pug:"


@cache
def _root(folder: str) -> Path:
    installed = _PACKAGE / folder  # a wheel: the folder sits inside the package
    if installed.is_dir():
        return installed
    return _PACKAGE.parent / folder  # a checkout or an editable install: top level


def bundled(relative: str) -> Path:
    """A shipped file or folder, as a real path: ``bundled("kb/rover.pug")``."""
    folder, _, rest = relative.replace("\\", "/").partition("/")
    if folder not in FOLDERS:
        raise ValueError(f"not a shipped folder: {folder!r} (one of {', '.join(FOLDERS)})")
    root = _root(folder)
    return root / rest if rest else root


def from_name(name: str) -> Path:
    """The file a stable name ``pug:FOLDER/FILE`` names (ValueError: not a shipped folder)."""
    return bundled(name.removeprefix(SCHEME))


def stable_name(path: str | Path) -> str | None:
    """``pug:kb/rover.pug`` for a file shipped with pug, else None."""
    real = Path(path).resolve()
    for folder in FOLDERS:
        try:
            rest = real.relative_to(_root(folder).resolve())
        except ValueError:
            continue
        return f"{SCHEME}{folder}/{rest.as_posix()}"
    return None


def locate(include: str, base: Path) -> Path:
    """Where an ``include`` written in a file of folder `base` points: a stable name is
    resolved here, any other path is relative to the including file."""
    return from_name(include) if include.startswith(SCHEME) else base / include


def include_path(path: str | Path, base: Path) -> str:
    """What a written file in folder `base` includes to reach `path`: a bundled file by
    its stable name, a near file relatively (a project stays movable), a far one by its
    absolute path."""
    name = stable_name(path)
    if name is not None:
        return name
    real = Path(path).resolve()
    rel = os.path.relpath(real, Path(base).resolve())
    return rel if rel.count("..") <= 2 else str(real)


def bundled_names(folder: str, sub: str = "") -> list[str]:
    """The names of the bundled .pug files in a folder: ``bundled_names("scenarios")``."""
    root = bundled(f"{folder}/{sub}" if sub else folder)
    return sorted(p.stem for p in root.glob("*.pug"))


def resolve(name: str, folder: str, sub: str = "") -> str:
    """A path as given, or the name of a bundled file (`pug run approach`); a name that
    is neither is the user's error, listing what is bundled."""
    from pug.errors import PugError, did_you_mean

    if name.startswith(SCHEME):
        try:
            return str(from_name(name))  # a missing one is reported by the loader
        except ValueError as exc:
            raise PugError(None, f"'{name}': {exc}") from None
    if Path(name).is_file() or name.endswith(".pug"):
        # a path: a missing one is reported by the loader, at FILE:1:1. A folder is not
        # one: `pug sweep corridor -o corridor --resume` means the family, not its results
        return name
    found = bundled(f"{folder}/{sub}/{name}.pug" if sub else f"{folder}/{name}.pug")
    if found.is_file():
        return str(found)  # also a name inside a bundled folder: "families/approach"
    if "/" in name or "\\" in name:
        return name  # a path after all: the loader reports it missing
    names = bundled_names(folder, sub)
    what = "family" if sub == "families" else "knowledge file" if folder == "kb" else "scenario"
    raise PugError(
        None,
        f"'{name}' is neither a file nor a bundled {what} (bundled: {', '.join(names)}){did_you_mean(name, names)}",
    )
