"""`pug check`: load files and validate their knowledge, reporting every error.

Loading (pug/syntax/loader.py) finds what is wrong with the text and its structure:
syntax, unknown or missing fields, bad numbers, include cycles, missing includes,
duplicate definitions. The `Checker` then validates the meaning of what loaded, each
rule naming the exact place it was broken (docs/language.md, "What `pug check`
checks", is the reference):

* variables: every variable an expression, a head or a :target uses is bound: by an
  :elements pattern, a :conditions pattern not inside (not ...), an earlier :binds,
  a motive's head (matched against beliefs), or a skill's :target ^id (matched against
  the goal it serves). Head arguments of skills and processes are *not* binders: they
  name what the :elements bind. A function body uses only its parameters.
* names: a :conditions predicate is a concept or an entity type (a type used in some
  :elements, a scenario's :entities or a control declaration); a :target, a motive's
  head and a scenario goal are concepts; an operator is a primitive of pug/expr.py or a
  `function`, called with the right number of arguments; every skill :control
  attribute is declared by (control TYPE ^attr :max M). Near misses get a "did you mean".
* structure: no recursive functions, no concept defined through itself via :conditions,
  $MISMATCH only in a skill's :control, a scenario's world is known, and its goals are
  concept instances over constant ids.

A name left undefined because its own definition had an error (or because a whole file
could not be read) is not reported again where it is used.

The rules live in three modules, joined by `Checker`: `rules.py` (the checker's state,
expression and scope rules, and the fields every form shares), `forms.py` (functions,
concepts, skills, processes, motives; recursion and cycles) and `worlds.py` (scenarios
and families against their worlds).
"""

from __future__ import annotations

from collections.abc import Iterable

from pug.check.forms import FormRules
from pug.check.worlds import WorldRules
from pug.errors import PugError, PugWarning, Span
from pug.memory import KnowledgeBase
from pug.syntax import ast
from pug.syntax.forms import form_of
from pug.syntax.loader import Loader

__all__ = ["Checker", "check_files", "check_kb"]


class Checker(FormRules, WorldRules):
    """Semantic validation of loaded knowledge; `run()` returns every error found."""

    def run(self) -> list[PugError]:
        for form in self.forms:
            self._unbound_seen: set[str] = set()  # each unbound variable once per form
            spec = form_of(form)
            check = getattr(self, f"check_{spec.keyword}", None) if spec is not None else None
            if check is not None:  # includes and controls have nothing to check here
                check(form)
        self.check_recursive_functions()
        self.check_concept_cycles()
        self.check_changed_attributes()
        return self.errors


def check_files(
    files: Iterable[str], warnings: list[PugError] | None = None, *, each: bool = False
) -> tuple[list[PugError], dict[str, str]]:
    """Load the files together into one knowledge base (with their includes), as
    `pug run SCENARIO --kb ...` does, and check it; `each`: check every file on its own
    instead. Every error found, each once even when several files include the same
    one, and the texts they point into. Warnings (PugWarning) are appended to
    `warnings` when given."""
    files = [str(f) for f in files]
    errors: list[PugError] = []
    sources: dict[str, str] = {}
    seen: set[tuple[Span | None, str]] = set()
    for group in [[f] for f in files] if each else [files]:
        loader = Loader()
        for name in group:
            loader.load(name)
        sources.update(loader.kb.sources)
        found = list(loader.errors)
        checker = Checker(loader.kb, loader.modules, broken=loader.broken, incomplete=loader.incomplete)
        found += checker.run()
        for name in group:
            found += _no_forms(name, loader, found)
        for error in _ordered(found + checker.warnings, loader.kb.files):
            key = (error.span, error.message)
            if key not in seen:
                seen.add(key)
                if isinstance(error, PugWarning):
                    if warnings is not None:
                        warnings.append(error)
                else:
                    errors.append(error)
    return errors, sources


def check_kb(kb: KnowledgeBase, modules: Iterable[ast.Module] | None = None) -> list[PugError]:
    """The semantic errors of a knowledge base (e.g. one the learner extended)."""
    return Checker(kb, modules).run()


def _no_forms(name: str, loader: Loader, found: list[PugError]) -> list[PugError]:
    """A file named to `pug check` that holds no forms at all is an error (an empty or
    comment-only file is almost always the wrong file)."""
    module = next((m for m in loader.modules if m.file == name), None)
    if module is None or module.forms:
        return []
    if any(e.span is not None and e.span.file == name for e in found):
        return []
    return [PugError(Span(name, 1, 1), "file holds no forms", source=loader.kb.sources.get(name))]


def _ordered(errors: list[PugError], files: list[str]) -> list[PugError]:
    rank = {f: i for i, f in enumerate(files)}

    def key(e: PugError):
        if e.span is None:
            return (2, 0, 0, 0)
        return (0 if e.span.file in rank else 1, rank.get(e.span.file, 0), e.span.line, e.span.column)

    return sorted(errors, key=key)
