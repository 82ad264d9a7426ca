"""Result files of a run, written so that an interruption never leaves a broken file.

CSV tables are append-only: the header first, then each row as one whole line,
flushed at once. Small documents (model.yaml) are replaced atomically. Floats
are written with ``repr`` (shortest exact form), so equal runs give equal bytes.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable

__all__ = ["CsvLog", "write_atomic", "format_value"]


def format_value(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    text = str(value)
    if any(c in text for c in ',"\n'):
        text = '"' + text.replace('"', '""') + '"'
    return text


class CsvLog:
    """Append-only CSV table with a fixed column list."""

    def __init__(self, path: str | Path, columns: Iterable[str]):
        self.path = Path(path)
        self.columns = tuple(columns)
        self._file = open(self.path, "w", newline="")
        self._write_line(self.columns)

    def _write_line(self, values) -> None:
        self._file.write(",".join(format_value(v) for v in values) + "\n")
        self._file.flush()

    def append(self, row: dict) -> None:
        missing = set(self.columns) - set(row)
        if missing:
            raise KeyError(f"{self.path.name}: row lacks columns {sorted(missing)}")
        self._write_line(row[c] for c in self.columns)

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> "CsvLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_atomic(path: str | Path, text: str) -> None:
    """Replace ``path`` with ``text`` in one step (write a sibling, then rename)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
