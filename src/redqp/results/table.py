"""``results.csv`` as a typed table: one :class:`pandas.DataFrame` row per run.

The CSV stays the interchange format (:mod:`redqp.results.store` writes it); this module reads it
into columns of the right type, so that the report never parses a cell twice:

* the float columns of :data:`~redqp.results.columns.RESULT_COLUMNS` (:data:`FLOAT_COLUMNS`; those
  older files lack, :data:`OPTIONAL_FLOAT_COLUMNS`, when the CSV has them) as ``float64``, an empty
  cell as NaN;
* its integer columns (:data:`INT_COLUMNS`: ``solver_failures``) as ``int64``;
* ``status`` as :class:`redqp.status.RunStatus` (the primary word; an older CSV that wrote
  ``"diverged: reason"`` gives ``diverged`` with the reason moved to ``detail``);
* ``flags`` as a ``frozenset`` of :class:`~redqp.status.RunStatus` (:func:`redqp.status.parse_flags`;
  a CSV without the column gets the primary status alone);
* ``detail`` as text (empty when absent);
* every other column (run, experiment, method, swept keys, …) as text.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from redqp.errors import ResultsError
from redqp.results.columns import OPTIONAL, columns_of_kind
from redqp.status import RunStatus, parse_flags

#: The columns read as floats (an empty cell is NaN), in column order (units: :mod:`redqp.results.columns`).
FLOAT_COLUMNS: tuple[str, ...] = columns_of_kind("float")
#: The columns read as integers (an empty cell is 0).
INT_COLUMNS: tuple[str, ...] = columns_of_kind("int")
#: The float columns older results files lack (:data:`~redqp.results.columns.OPTIONAL`), in column order.
OPTIONAL_FLOAT_COLUMNS: tuple[str, ...] = tuple(c for c in FLOAT_COLUMNS if c in OPTIONAL)


def _status(text: str) -> tuple[RunStatus, str]:
    word, _, rest = str(text).partition(":")
    try:
        return RunStatus(word.strip()), rest.strip()
    except ValueError:
        allowed = ", ".join(s.value for s in RunStatus)
        raise ResultsError(f"status {text!r} is not a run status; allowed: {allowed}") from None


def _float(text: str, column: str, path: str | Path) -> float:
    if text == "":
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise ResultsError(f"{path}: column {column!r}: {text!r} is not a number") from None


def read_table(path: str | Path) -> pd.DataFrame:
    """``results.csv`` at ``path`` as a typed DataFrame (one row per run, in file order).

    Raises:
        ResultsError: The file cannot be read, a metric cell is not a number, or a status or flag
            is not a :class:`~redqp.status.RunStatus`.
    """
    path = Path(path)
    try:
        raw = pd.read_csv(path, dtype=str, keep_default_na=False)
    except (OSError, ValueError) as exc:
        raise ResultsError(f"{path}: cannot be read as CSV: {exc}") from exc
    return typed(raw, path)


def typed(raw: pd.DataFrame, path: str | Path) -> pd.DataFrame:
    """The text cells of ``raw`` (one row per run, as in ``results.csv``) typed as :func:`read_table` does.

    Raises:
        ResultsError: A metric cell is not a number, or a status or flag is not a
            :class:`~redqp.status.RunStatus` (the message names ``path`` and the column).
    """
    table = raw.copy()
    for column in FLOAT_COLUMNS:
        if column in raw:
            table[column] = [_float(v, column, path) for v in raw[column]]
    for column in INT_COLUMNS:
        if column in raw:
            table[column] = [int(v) if v else 0 for v in raw[column]]
    if "status" in raw:
        parsed = [_status(v) for v in raw["status"]]
        table["status"] = [s for s, _ in parsed]
        detail = list(raw["detail"]) if "detail" in raw else ["" for _ in parsed]
        table["detail"] = [d or rest for d, (_, rest) in zip(detail, parsed, strict=True)]
        if "flags" in raw:
            try:
                table["flags"] = [parse_flags(v) for v in raw["flags"]]
            except ValueError as exc:
                raise ResultsError(f"{path}: column 'flags': {exc}") from None
        else:
            table["flags"] = [frozenset({s}) - {RunStatus.OK} for s, _ in parsed]
    return table


def optional_columns(table: pd.DataFrame) -> list[str]:
    """The columns of :data:`OPTIONAL_FLOAT_COLUMNS` the table has, in that order."""
    return [c for c in OPTIONAL_FLOAT_COLUMNS if c in table.columns]


__all__ = ["FLOAT_COLUMNS", "INT_COLUMNS", "OPTIONAL_FLOAT_COLUMNS", "optional_columns", "read_table", "typed"]
