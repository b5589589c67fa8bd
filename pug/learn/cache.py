"""Caches of the learner's stages that are pure functions of knowledge (issue 11).

Target analysis and retrieval (`Learner._analysed`), what the processes can change
(`analyse.changeable`) and what a concept's veracity compares its variables with
(`analyse._landmarks`) read only the knowledge base's forms, never the state. They are
kept here under the knowledge base's `content_key()` (pug/memory.py: loaded forms by
identity, learned forms by value), so a later learner call, or the next instance of a
sweep in the same worker process (each instance forks the same loaded knowledge and
learns equal forms again), finds them computed. Kept values are shared: callers only
read them.

What depends on the state (the reachable range, every maximisation over it) is not
kept here: `analyse.bound` remembers those per exact state. `clear()` empties every
cache (a test compares a learner run with warm caches to one with empty ones).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable

KEPT = 256  # entries per cache; the oldest goes first (a sweep's instances share few keys)


class Cache:
    """Values computed once per key."""

    __slots__ = ("_entries", "hits", "misses")

    def __init__(self) -> None:
        self._entries: dict[Hashable, object] = {}
        self.hits = 0
        self.misses = 0

    def get(self, key: Hashable, compute: Callable[[], object]) -> object:
        """compute(), remembered under key."""
        try:
            value = self._entries[key]
        except KeyError:
            self.misses += 1
            value = compute()
            if len(self._entries) >= KEPT:
                self._entries.pop(next(iter(self._entries)))
            self._entries[key] = value
            return value
        self.hits += 1
        return value

    def clear(self) -> None:
        self._entries.clear()


_ALL: list[Cache] = []


def cache() -> Cache:
    """A new cache, emptied by `clear()`."""
    c = Cache()
    _ALL.append(c)
    return c


def clear() -> None:
    for c in _ALL:
        c.clear()
