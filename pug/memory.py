"""Long-term memories (paper §2.1): concepts, skills, processes and motives, plus the
functions, control declarations and scenarios a knowledge base also holds.

A `KnowledgeBase` is filled from parsed modules by the loader and grows when the
learner adds skills and concepts; duplicate names are user errors naming both places.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from pug.errors import PugError
from pug.syntax import ast
from pug.syntax.forms import TABLES, form_of

_POSITIONED: dict[str, tuple] = {}  # repr of a learned form -> (file, text, positioned form)
POSITIONED_KEPT = 256


@dataclass
class KnowledgeBase:
    functions: dict[str, ast.Function] = field(default_factory=dict)
    controls: dict[tuple[str, str], ast.Control] = field(default_factory=dict)
    concepts: dict[str, ast.Concept] = field(default_factory=dict)
    skills: dict[str, ast.Skill] = field(default_factory=dict)
    processes: dict[str, ast.Process] = field(default_factory=dict)
    motives: list[ast.Motive] = field(default_factory=list)
    scenarios: dict[str, ast.Scenario] = field(default_factory=dict)
    families: dict[str, ast.Family] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)
    # the loaded files that define knowledge (any form but an include, a scenario or a
    # family), in load order: what a learned file includes (set by the loader)
    knowledge_files: list[str] = field(default_factory=list)
    sources: dict[str, str] = field(default_factory=dict)  # file -> text, for error lines
    learned: list[ast.Concept | ast.Skill] = field(default_factory=list)  # in order learned
    version: int = 0  # bumped on every change, so compiled caches know when to refresh
    _motive_heads: dict = field(default_factory=dict, repr=False)  # head -> motive, for duplicates
    _content: tuple | None = field(default=None, repr=False)  # (version, Content) of content_key()

    def add(self, form: ast.Form) -> None:
        """Add one form to its table (pug/syntax/forms.py); raises PugError on a duplicate
        definition."""
        spec = form_of(form)
        if spec is None or spec.table is None:
            return
        table = getattr(self, spec.table)
        key = spec.key(form)
        if isinstance(table, list):  # motives: one per head
            previous = self._motive_heads.get(key)
            if previous is not None:
                raise self._duplicate(form, previous, spec.keyword, form.name)
            self._motive_heads[key] = form
            table.append(form)
        else:
            if key in table:
                name = key if isinstance(key, str) else f"{key[0]} ^{key[1]}"
                raise self._duplicate(form, table[key], spec.keyword, name)
            table[key] = form
        self.version += 1

    def _duplicate(self, form, previous, what: str, name: str) -> PugError:
        where = str(previous.span) if previous.span else "unknown location"
        return PugError(
            form.span,
            f"duplicate {what} '{name}' (first defined at {where})",
            source=self.sources.get(form.span.file) if form.span else None,
        )

    def fork(self) -> KnowledgeBase:
        """An independent copy to learn into (the forms themselves are immutable)."""
        tables = {name: type(getattr(self, name))(getattr(self, name)) for name in TABLES}
        return KnowledgeBase(
            **tables,
            files=list(self.files),
            knowledge_files=list(self.knowledge_files),
            sources=dict(self.sources),  # a fork's learned texts are its own
            learned=list(self.learned),
            version=self.version,
            _motive_heads=dict(self._motive_heads),
            _content=(self.version, self.content_key()),  # the same forms: the same key
        )

    def content_key(self) -> Content:
        """What this knowledge holds, as a key for caches of what is computed from it
        alone (pug/learn/cache.py); worked out once per version."""
        if self._content is None or self._content[0] != self.version:
            self._content = (self.version, Content(self))
        return self._content[1]

    def learn(self, form: ast.Concept | ast.Skill) -> ast.Concept | ast.Skill:
        """Add a learned form, positioned in its own printed text: a fault inside it at run
        time then names the form and, through its provenance comment, the goal it was
        learned for (its "file" is ``learned skill NAME (PROVENANCE)``). Returns the form
        as stored (equal to the one given)."""
        form = self._positioned(form)
        self.add(form)
        self.learned.append(form)
        return form

    def _positioned(self, form: ast.Concept | ast.Skill) -> ast.Concept | ast.Skill:
        # a sweep's instances learn equal forms again and again: print each once. Keyed
        # by repr, not by the form: equal forms may differ in a 0.0 against a -0.0
        key = repr(form)
        hit = _POSITIONED.get(key)
        if hit is None:
            hit = self._print_positioned(form)
            if len(_POSITIONED) >= POSITIONED_KEPT:
                _POSITIONED.pop(next(iter(_POSITIONED)))
            _POSITIONED[key] = hit
        file, text, out = hit
        if file is not None:
            self.sources[file] = text
        return out

    @staticmethod
    def _print_positioned(form: ast.Concept | ast.Skill) -> tuple[str | None, str | None, ast.Concept | ast.Skill]:
        """(file, text, form as stored): `learn`'s printing, a pure function of form."""
        from pug.syntax.builder import build
        from pug.syntax.printer import positioned

        spec = form_of(form)
        comment = getattr(form, "comment", None)  # a learned function carries none
        why = comment.splitlines()[0].removeprefix("learned by pug: ") if comment else ""
        file = f"learned {spec.keyword} {form.name}" + (f" ({why})" if why else "")
        # the printed text with the spans a reader would give it (no reparse)
        text, sexpr = positioned(form, file)
        module, errors = build((sexpr,), file, text)
        if errors or len(module.forms) != 1:  # the printer and reader disagree: a bug, keep the form as given
            return None, None, form
        return (
            file,
            text,
            dataclasses.replace(module.forms[0], comment=comment) if comment is not None else module.forms[0],
        )

    def control_max(self, entity: str, attr: str) -> float | None:
        control = self.controls.get((entity, attr))
        return control.max if control else None

    def control_attrs(self) -> set[str]:
        return {attr for _, attr in self.controls}

    def skills_for(self, predicate: str, negated: bool) -> list[ast.Skill]:
        """Skills whose :target is (not) an instance of `predicate`, in definition order."""
        out = []
        for skill in self.skills.values():
            t = skill.target
            if isinstance(t, ast.Not) == negated:
                pattern = t.pattern if isinstance(t, ast.Not) else t
                if pattern is not None and pattern.type == predicate:
                    out.append(skill)
        return out


class Content:
    """The forms of a knowledge base as one key. Loaded forms count by identity (they
    are immutable and this key holds them, so their identities cannot be reused while
    it lives): forks of one loaded knowledge base share them. Learned forms count by
    value, since each sweep instance learns its own copies of the same forms (a form's
    span and provenance comment take no part in its equality)."""

    __slots__ = ("_forms", "_ids", "_learned", "_hash")

    def __init__(self, kb: KnowledgeBase) -> None:
        learned = {id(f) for f in kb.learned}
        forms = []
        for name in TABLES:
            table = getattr(kb, name)
            forms.extend(f for f in (table.values() if isinstance(table, dict) else table) if id(f) not in learned)
            forms.append(name)  # the tables' boundaries
        self._forms = tuple(forms)
        self._ids = tuple(map(id, forms))
        self._learned = tuple(kb.learned)
        self._hash = hash((self._ids, self._learned))

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        return self is other or (
            isinstance(other, Content)
            and self._hash == other._hash
            and self._ids == other._ids
            and self._learned == other._learned
        )
