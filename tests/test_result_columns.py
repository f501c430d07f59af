"""The columns of results.csv are declared once (:mod:`redqp.results.columns`); every reader follows it."""

from __future__ import annotations

import csv
from dataclasses import fields
from pathlib import Path

import pytest

from redqp.config.comparison import load_plan
from redqp.config.distributions import DISTRIBUTION_METRICS
from redqp.execution.tasks import base_row, error_row
from redqp.report import distributions, montecarlo, robustness, sections
from redqp.report.data import KNOWN_COLUMNS, load_results
from redqp.results.columns import COLUMNS, OPTIONAL, RESULT_COLUMNS, RunMetrics, columns_of_kind
from redqp.results.store import ResultsStore
from redqp.results.table import FLOAT_COLUMNS, INT_COLUMNS, OPTIONAL_FLOAT_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
COMPARISONS = sorted((ROOT / "comparisons").glob("*/results.csv"))


def _header(path: Path) -> list[str]:
    with path.open(newline="", encoding="utf-8") as fh:
        return next(csv.reader(fh))


@pytest.mark.parametrize("path", COMPARISONS, ids=lambda p: p.parent.name)
def test_committed_results_have_the_declared_columns_in_order(path: Path) -> None:
    """Each committed results.csv starts with the declared columns in the declared order, then its swept keys.

    A file may lack only columns added after it was written (:data:`OPTIONAL`, until the
    comparison is regenerated).
    """
    header = _header(path)
    present = [c for c in COLUMNS if c in header]
    assert header[: len(present)] == present
    assert not set(header[len(present) :]) & set(COLUMNS)
    assert set(COLUMNS) - set(present) <= OPTIONAL


def test_there_are_committed_results_to_compare() -> None:
    """The check above has files to read (an empty glob would pass it)."""
    assert len(COMPARISONS) >= 4


def test_the_metric_columns_are_run_metrics_fields_in_order() -> None:
    """RunMetrics' fields are the metric columns, between the status columns and the run's bookkeeping."""
    names = [f.name for f in fields(RunMetrics)]
    start = COLUMNS.index("detail") + 1
    assert list(COLUMNS[start : start + len(names)]) == names
    assert COLUMNS[start + len(names)] == "transient_s"


def test_kinds_follow_the_field_types() -> None:
    """An ``int`` field is an int column, a ``float`` one a float column; the typed table reads those lists."""
    assert INT_COLUMNS == ("solver_failures",) == columns_of_kind("int")
    assert isinstance(RunMetrics.empty().solver_failures, int)
    assert set(FLOAT_COLUMNS) >= {f.name for f in fields(RunMetrics)} - {"solver_failures"}
    assert {"alpha", "transient_s", "wall_s"} <= set(FLOAT_COLUMNS)
    assert set(OPTIONAL_FLOAT_COLUMNS) == OPTIONAL & set(FLOAT_COLUMNS)


def test_every_column_is_described_and_names_are_unique() -> None:
    """No column without a description, none declared twice; NaN columns added later say since when."""
    assert len(set(COLUMNS)) == len(COLUMNS)
    assert all(c.doc.description for c in RESULT_COLUMNS)
    assert {"min_distance", "contact_time", "influence_time", "lyapunov_initial"} <= OPTIONAL
    assert not OPTIONAL & {"run", "config_hash", "status", "rms_error", "wall_s"}


def test_rows_fill_exactly_the_declared_columns() -> None:
    """An error row (base row, empty metrics, status, timing, trace) has a value for every declared column."""
    plan = load_plan(ROOT / "comparisons" / "paper" / "comparison.yaml")
    row = error_row(plan.runs[0], RuntimeError("boom"))
    assert set(row) - set(base_row(plan.runs[0])) <= set(COLUMNS)
    assert [c for c in COLUMNS if c not in row] == []


def test_the_report_knows_every_declared_column_and_only_those() -> None:
    """The report's known columns are the declaration's; its metric tables name declared columns only."""
    assert frozenset(COLUMNS) == KNOWN_COLUMNS
    used = {
        *DISTRIBUTION_METRICS,
        *distributions.QUANTITIES,
        *montecarlo.METRICS,
        *(column for column, *_ in robustness._MATRICES),
        *sections._OPTIONAL_HEADERS,
    }
    assert sorted(used - set(COLUMNS)) == []


def test_a_file_without_the_optional_columns_is_read(tmp_path: Path) -> None:
    """A results.csv lacking the columns added later loads (as NaN); lacking any other column it does not."""
    store = ResultsStore(tmp_path)
    row = {c: "0" for c in COLUMNS} | {"run": "a/pseudoinverse", "experiment": "a", "status": "ok", "flags": "ok"}
    old = [c for c in COLUMNS if c not in OPTIONAL]
    with store.results_csv.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=old, extrasaction="ignore")
        writer.writeheader()
        writer.writerow(row)
    data = load_results(tmp_path, plots=False)
    assert [r.name for r in data.runs] == ["a/pseudoinverse"]
    assert "min_distance" not in data.table.columns
    with store.results_csv.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=[c for c in old if c != "wall_s"], extrasaction="ignore")
        writer.writeheader()
        writer.writerow(row)
    with pytest.raises(Exception, match="wall_s"):
        load_results(tmp_path, plots=False)
