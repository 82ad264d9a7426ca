"""Result files of a run, written so that an interruption never leaves a broken file.

CSV tables are append-only: the header first, then each row as one whole line,
flushed at once. Small documents (model.yaml) are replaced atomically. Floats
are written with ``repr`` (shortest exact form), so equal runs give equal bytes.

Collected tables (``bodyschema-collect``) are plain CSV, or, for the committed
``results/``, *compact*: floats rounded to ``COMPACT_DIGITS`` significant digits
and xz-compressed (``NAME.csv.xz``: no timestamp, so byte-reproducible, and read by
pandas directly; 20 % smaller than gzip here). :func:`read_table` reads either form
(and ``.csv.gz``, the earlier compact form).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["check_output_dir", "check_output_file", "COMPLETE_MARKER", "PLATFORM_FILE", "read_marker", "CsvLog", "write_atomic", "format_value", "read_table", "table_path", "write_table", "COMPACT_DIGITS"]

#: Written last into a run's folder: the digest of its config. Its presence means the run is complete.
COMPLETE_MARKER = "complete.json"
#: Written by ``bodyschema-collect`` beside a sweep's tables: what computed its runs (:mod:`bodyschema.collect`).
PLATFORM_FILE = "platform.json"


def read_marker(run_dir) -> dict:
    """A run folder's completion marker (its config digests), or {} where there is none or it is unreadable."""
    import json

    try:
        marker = json.loads((Path(run_dir) / COMPLETE_MARKER).read_text())
    except (OSError, ValueError):
        return {}
    return marker if isinstance(marker, dict) else {}
#: Significant digits kept in compact tables: errors of 1e-6 relative, far below run-to-run noise.
COMPACT_DIGITS = 6
#: Suffixes of compact tables, the one written first.
COMPACT_SUFFIXES = (".csv.xz", ".csv.gz")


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

    def __init__(self, path: str | Path, columns: Iterable[str], resume_at: int | None = None):
        """A new table with its header, or (``resume_at``, bytes) the existing one cut to that length and
        continued: the rows of an interrupted run up to its checkpoint."""
        self.path = Path(path)
        self.columns = tuple(columns)
        if resume_at is None:
            self._file = open(self.path, "w", newline="")
            self._write_line(self.columns)
        else:
            os.truncate(self.path, resume_at)
            self._file = open(self.path, "a", newline="")

    def tell(self) -> int:
        """Bytes written so far (the whole file)."""
        return self._file.tell()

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

    def __enter__(self) -> CsvLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _in_the_way(folder: Path) -> str | None:
    """Why no file can be made inside ``folder`` (made if missing), or None."""
    ancestor = folder
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        return f"'{ancestor}' is a file, not a folder"
    if not os.access(ancestor, os.W_OK | os.X_OK):
        return f"'{ancestor}' is not writable"
    return None


def check_output_dir(path: str | Path, what: str) -> Path:
    """``path`` if it is, or can be made, a writable folder; else a one-line ``ValueError`` naming
    ``what`` (the option or key), the path and the part of it that is in the way."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {path}: is a file, not a folder")
    problem = _in_the_way(path)
    if problem:
        raise ValueError(f"{what} {path}: {problem}")
    return path


def check_output_file(path: str | Path, what: str) -> Path:
    """``path`` if a file can be written there (its folder is made if missing); else a one-line
    ``ValueError`` naming ``what`` and the problem."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{what} {path}: is a folder, not a file")
    problem = _in_the_way(path.parent)
    if problem:
        raise ValueError(f"{what} {path}: {problem}")
    return path


def write_atomic(path: str | Path, text: str) -> None:
    """Replace ``path`` with ``text`` in one step (write a sibling, then rename)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def table_path(folder: str | Path, name: str) -> Path | None:
    """``folder/name.csv.xz``, ``.csv.gz`` or ``.csv``, whichever exists (compact first), else None."""
    for suffix in COMPACT_SUFFIXES + (".csv",):
        path = Path(folder) / f"{name}{suffix}"
        if path.exists():
            return path
    return None


def read_table(folder: str | Path, name: str) -> pd.DataFrame | None:
    """The collected table ``name`` of ``folder`` (plain or compact), or None if it has none."""
    import pandas as pd  # here, not at import: 0.6 s of every command's start

    path = table_path(folder, name)
    return None if path is None else pd.read_csv(path)


def _round_text(column: pd.Series, digits: int) -> pd.Series:
    """Text cells of a float column rounded to ``digits`` significant digits; other columns unchanged."""
    import pandas as pd

    numbers = pd.to_numeric(column, errors="coerce")
    is_number = numbers.notna()
    if not is_number.any() or not (is_number | (column == "")).all():
        return column  # text or mixed column: keep as is
    if not column[is_number].str.contains(r"[.eE]").any():
        return column  # integers (steps, seeds, counts) stay exact
    out = column.copy()
    out[is_number] = [f"{x:.{digits}g}" for x in numbers[is_number]]
    return out


def write_table(frame: pd.DataFrame, folder: str | Path, name: str, compact: bool = False) -> Path:
    """Write a table of text cells as ``name.csv``, or rounded and xz-compressed as ``name.csv.xz``.

    The other forms of the same table are removed, so that a folder never holds two versions.
    The file is written beside its destination and renamed, so an interruption leaves the old one.
    """
    folder = Path(folder)
    path = folder / (f"{name}{COMPACT_SUFFIXES[0]}" if compact else f"{name}.csv")
    tmp = path.with_name(f".{path.name}.tmp")
    if compact:
        frame = frame.apply(_round_text, digits=COMPACT_DIGITS)
        frame.to_csv(tmp, index=False, compression={"method": "xz", "preset": 9})
    else:
        frame.to_csv(tmp, index=False)
    os.replace(tmp, path)
    for suffix in COMPACT_SUFFIXES + (".csv",):
        if folder / f"{name}{suffix}" != path:
            (folder / f"{name}{suffix}").unlink(missing_ok=True)
    return path
