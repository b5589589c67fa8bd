"""The one resolver for files shipped with pug: the grammar, knowledge bases, scenarios.

In the source tree they are the top-level folders ``grammars/``, ``kb/`` and
``scenarios/``; setuptools maps them onto ``pug.grammars``, ``pug.kb`` and
``pug.scenarios`` in the wheel (pyproject ``package-dir``), so a non-editable install
finds them inside the package and an editable one (or a plain checkout) finds them at
the top of the source tree. (``importlib.resources`` is no help here: the data folders
have no ``__init__.py``, and a namespace package's files are not one real path.)
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

#: the shipped folders, each a data package of its own
FOLDERS = ("grammars", "kb", "scenarios")

_PACKAGE = Path(__file__).resolve().parent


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


def bundled_names(folder: str, sub: str = "") -> list[str]:
    """The names of the bundled .pug files in a folder: ``bundled_names("scenarios")``."""
    root = bundled(f"{folder}/{sub}" if sub else folder)
    return sorted(p.stem for p in root.glob("*.pug"))


def resolve(name: str, folder: str, sub: str = "") -> str:
    """A path as given, or the name of a bundled file (`pug run approach`); a name that
    is neither is the user's error, listing what is bundled."""
    from pug.errors import PugError, did_you_mean

    if Path(name).exists() or name.endswith(".pug"):
        return name  # a path: a missing one is reported by the loader, at FILE:1:1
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
