"""Source positions and the one error type for mistakes a user can make.

A `PugError` carries where it happened and is rendered as
``FILE:LINE:COL: error: MESSAGE`` followed by the source line and a caret; one that
belongs to no .pug text (an output path, a scheduler address) is one plain line,
``pug: error: MESSAGE``.
Anything else that escapes is an internal bug, never a user error.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True, slots=True)
class Span:
    """A region of a source file; lines and columns count from 1."""

    file: str
    line: int
    column: int
    end_line: int | None = None
    end_column: int | None = None

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"


class PugError(Exception):
    """A mistake in user input: a file, its syntax, its meaning, or a runtime fault."""

    severity = "error"

    def __init__(self, span: Span | None, message: str, *, source: str | None = None, note: str = "") -> None:
        super().__init__(message)
        self.span = span
        self.message = message
        self.source = source  # the file's text, when already in memory
        self.note = note  # lines printed after the caret (e.g. a learned form's whole text)

    def render(self, sources: dict[str, str] | None = None) -> str:
        if self.span is None:  # no .pug text to point into: one plain line (CONTRACT §2)
            return f"pug: {self.severity}: {self.message}"
        lines = [f"{self.span}: {self.severity}: {self.message}"]
        if self.source is None and sources and self.span is not None:
            self.source = sources.get(self.span.file)
        text = self._source_line()
        if text is not None and self.span is not None:
            lines.append(f"  {text}")
            lines.append("  " + " " * (self.span.column - 1) + "^")
        if self.note:
            lines.append(self.note)
        return "\n".join(lines)

    def _source_line(self) -> str | None:
        if self.span is None:
            return None
        text = self.source
        if text is None:
            try:
                text = Path(self.span.file).read_text(encoding="utf-8", errors="replace")
            except OSError:
                return None
        rows = text.splitlines()
        if 1 <= self.span.line <= len(rows):
            return rows[self.span.line - 1].expandtabs(1)
        return None


class PugWarning(PugError):
    """Something that is probably a mistake but does not stop a run: printed as
    ``FILE:LINE:COL: warning: MESSAGE``, and the exit status is left alone."""

    severity = "warning"


class PugErrors(PugError):
    """Several user errors found in one pass, reported together. A PugError itself, so
    one `except PugError` catches every user error (the Python API promises that)."""

    def __init__(self, errors: list[PugError]) -> None:
        first = errors[0] if errors else None
        super().__init__(first.span if first else None, f"{len(errors)} error(s)")
        self.errors = errors

    def __str__(self) -> str:
        return "\n".join(
            f"{e.span}: {e.severity}: {e.message}" if e.span else f"pug: {e.severity}: {e.message}" for e in self.errors
        )

    def render(self, sources: dict[str, str] | None = None) -> str:
        return "\n".join(e.render(sources) for e in self.errors)


def closest(name: str, candidates) -> str | None:
    """The near-miss of `name` among candidates, or None."""
    import difflib

    close = difflib.get_close_matches(name, sorted(set(candidates)), n=1, cutoff=0.6)
    return close[0] if close else None


def did_you_mean(name: str, candidates) -> str:
    """A ' (did you mean X?)' suffix for a near-miss name, or ''."""
    close = closest(name, candidates)
    return f" (did you mean '{close}'?)" if close else ""
