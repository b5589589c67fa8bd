"""The run trace (CONTRACT §5): one JSON object a line, written as the run goes."""

from __future__ import annotations

import json
from typing import IO


class Trace:
    def __init__(self, stream: IO[str] | None) -> None:
        self.stream = stream

    def emit(self, record_type: str, /, **fields) -> None:
        if self.stream is None:
            return
        record = {"type": record_type, **fields}
        self.stream.write(json.dumps(record, sort_keys=False, default=_plain, allow_nan=False) + "\n")


def _plain(value: object) -> object:
    if isinstance(value, (set, frozenset, tuple)):
        return list(value)
    return str(value)
