"""The table of a sweep: :class:`SweepTable`, one row per flight, and its CSV form.

Columns: ``flight``, the swept parameters, the metrics, then the diagnostic
(:data:`~quadmanip.sweep.flying.DIAGNOSTIC_COLUMNS`). :meth:`SweepTable.to_csv` writes floats
with every digit, so that :meth:`SweepTable.read_csv` reads the same table back;
:func:`_csv_cell` and :func:`_parse_cell` are the cell format (the command's partial table
uses it too).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import QuadmanipError
from .errors import SweepError
from .flying import _nan_if_none
from .spec import SweepSpec

__all__ = ["SweepTable"]


@dataclass
class SweepTable:
    """One row per flight: ``flight``, the swept parameters, the metrics, the diagnostic.

    Attributes:
        columns: Column names, in order.
        rows: One dict per flight (flight order), keys = ``columns``.
        spec: The sweep that made it (``None`` for a table read from CSV).
    """

    columns: tuple[str, ...]
    rows: list[dict[str, Any]]
    spec: SweepSpec | None = None

    def __len__(self) -> int:
        return len(self.rows)

    def column(self, name: str) -> np.ndarray:
        """One column as an array (floats for numbers, bools, objects for text)."""
        if name not in self.columns:
            raise SweepError(f"no column {name!r}; columns: {list(self.columns)}")
        values = [r.get(name) for r in self.rows]
        if all(isinstance(v, (bool, np.bool_)) for v in values):
            return np.array(values, dtype=bool)
        try:
            return np.array([_nan_if_none(v) for v in values], dtype=float)
        except (TypeError, ValueError):
            return np.array(values, dtype=object)

    def __eq__(self, other: object) -> bool:
        """Same columns and the same values (NaN equals NaN), bit for bit."""
        if not isinstance(other, SweepTable) or self.columns != other.columns:
            return False
        if len(self.rows) != len(other.rows):
            return False
        for a, b in zip(self.rows, other.rows, strict=True):
            for c in self.columns:
                x, y = a.get(c), b.get(c)
                same_nan = isinstance(x, float) and isinstance(y, float) and x != x and y != y
                if not (same_nan or (type(x) is type(y) and x == y)):
                    return False
        return True

    def to_csv(self, path: str | Path) -> Path:
        """Write the table as CSV (floats with every digit, so that reading it back is exact;
        NaN as ``nan``, booleans as ``true``/``false``) atomically; returns the path."""
        from .._files import atomic_write

        path = Path(path)
        with atomic_write(path, "w") as fh:
            writer = csv.writer(fh, lineterminator="\n")
            writer.writerow(self.columns)
            for row in self.rows:
                writer.writerow([_csv_cell(row.get(c)) for c in self.columns])
        return path

    @classmethod
    def read_csv(cls, path: str | Path) -> SweepTable:
        """Read a table written by :meth:`to_csv`; a file that is not one (empty, unreadable,
        rows of another width, no ``flight`` column) raises :class:`SweepError` naming it."""
        if not isinstance(path, (str, Path)) or not str(path).strip():
            raise SweepError(f"path must be the path of a sweep table (CSV); got {path!r}")
        try:
            with open(path, newline="", encoding="utf-8") as fh:
                lines = list(csv.reader(fh))
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise SweepError(f"cannot read the sweep table {str(path)!r}: {exc}") from None
        if not lines or "flight" not in lines[0]:
            raise SweepError(
                f"{str(path)!r} is not a sweep table: expected a header row with a 'flight' "
                f"column; got {lines[0][:5] if lines else 'an empty file'!r}"
            )
        columns = tuple(lines[0])
        rows = []
        for number, line in enumerate(lines[1:], start=2):
            if len(line) != len(columns):
                raise SweepError(
                    f"{str(path)!r} line {number}: {len(line)} cells for {len(columns)} columns"
                )
            try:
                rows.append({c: _parse_cell(c, v) for c, v in zip(columns, line, strict=True)})
            except ValueError:
                raise SweepError(
                    f"{str(path)!r} line {number}: flight {line[columns.index('flight')]!r} is "
                    "not a flight number"
                ) from None
        return cls(columns, rows)

    def by_flight(self) -> dict[int, dict[str, Any]]:
        """The rows by flight index (``sweep(..., done=table.by_flight())`` resumes)."""
        return {int(r["flight"]): r for r in self.rows}

    def to_pandas(self):
        """A ``pandas.DataFrame`` of the table (needs pandas, not a dependency)."""
        try:
            import pandas as pd
        except ImportError:
            raise QuadmanipError(
                "SweepTable.to_pandas needs pandas, which quadmanip does not install: "
                "pip install pandas (or use to_csv / the columns as numpy arrays)"
            ) from None

        return pd.DataFrame(self.rows, columns=list(self.columns))


def _csv_cell(value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return "" if value is None else str(value)


def _parse_cell(column: str, text: str) -> Any:
    if column == "flight":
        return int(text)
    if text in ("true", "false"):
        return text == "true"
    if column == "divergence_cause":
        return text
    try:
        return float(text)
    except ValueError:
        return text
