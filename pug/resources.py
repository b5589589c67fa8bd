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
