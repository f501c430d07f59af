"""What a report is made from: a results folder read into typed runs with their plot data.

Inputs of a report (committed): ``results.csv`` (read by :func:`redqp.results.table.read_table`),
``metadata.json``, ``plotdata/`` (:mod:`redqp.report.plotdata`), ``notes.md`` if any; the traces
(``traces/``, not committed) only to refresh ``plotdata/``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
from pydantic import ValidationError

from redqp.config.report_spec import ReportSpec
from redqp.config.schema import RunConfig
from redqp.errors import ResultsError
from redqp.report import plotdata
from redqp.report.montecarlo import has_seed_axis
from redqp.report.robustness import read_notes
from redqp.report.runs import RunView
from redqp.results.columns import COLUMNS, OPTIONAL
from redqp.results.store import ResultsStore
from redqp.results.table import read_table

#: A plant within this much of its joint range [deg] counts as respecting it in the summaries.
LIMIT_TOLERANCE_DEG = 0.1
#: Columns of results.csv that are not swept settings: the fixed columns (:data:`~redqp.results.columns.COLUMNS`).
KNOWN_COLUMNS = frozenset(COLUMNS)


#: The violation cell of a run whose arm has no joint range (``max_limit_violation`` NaN).
NO_RANGES = "no ranges"


def has_ranges(runs: Sequence[RunView]) -> bool:
    """Whether any of ``runs`` measured a joint-range violation (a finite ``max_limit_violation``).

    A run that tracked but has NaN there ran an arm without joint ranges; a run that never
    tracked (``error``) has NaN everywhere and says nothing either way.
    """
    return any(math.isfinite(r.values.get("max_limit_violation", math.nan)) for r in runs)


def violation_cell(run: RunView, spec: str = ".3g") -> str:
    """``run``'s largest joint-range violation in degrees; :data:`NO_RANGES` when its arm has none."""
    radians = float(run.values.get("max_limit_violation", math.nan))
    if math.isnan(radians) and float(run.values.get("tracked_s", 0.0)) > 0:
        return NO_RANGES
    return num(math.degrees(radians), spec)


#: What the timing columns of a batched run measure (``engine`` = ``batched``).
BATCH_TIMING = (
    "Runs of the batched engine (`engine` = `batched`) were stepped together with the others of their batch: "
    "their solve times are the batch's vectorised step time shared equally among its runs (plus the run's own "
    "solver on the steps it solved alone) and their wall time is their share of the batch's, batch-level figures "
    "rather than measurements of the run alone."
)


def timing_note(runs: Sequence[RunView]) -> str:
    """:data:`BATCH_TIMING` (with a leading space) when any of ``runs`` ran batched, else ''."""
    return " " + BATCH_TIMING if any(r.row.get("engine") == "batched" for r in runs) else ""


def num(value: float, spec: str) -> str:
    """A number for a table cell: ``—`` for NaN, ``0`` for zero, else ``format(value, spec)``."""
    if math.isnan(value):
        return "—"
    if value == 0:
        return "0"
    return format(value, spec)


@dataclass
class ResultsData:
    """A results folder as the report sections see it."""

    root: Path
    rows: list[dict[str, str]]
    table: pd.DataFrame
    columns: list[str]
    metadata: dict[str, object]
    runs: list[RunView]
    notes: dict[str, str] = field(default_factory=dict)
    settings: ReportSpec = field(default_factory=ReportSpec)

    @property
    def store_columns(self) -> set[str]:
        """The columns that are not swept settings."""
        return set(KNOWN_COLUMNS)

    def swept_columns(self) -> list[str]:
        """Swept settings besides method and α (columns of results.csv beyond the known ones)."""
        return [c for c in self.columns if c not in KNOWN_COLUMNS]

    def experiments(self) -> list[str]:
        return list(dict.fromkeys(r.experiment for r in self.runs))

    def of(self, experiment: str) -> list[RunView]:
        return [r for r in self.runs if r.experiment == experiment]

    def sweeps_samples(self, runs: Sequence[RunView]) -> bool:
        """Whether ``runs`` take more than one value of the samples key (``report.samples``, the seed)."""
        return has_seed_axis(runs, self.columns, self.settings.samples)

    def first_samples(self, runs: Sequence[RunView]) -> list[RunView]:
        """The runs at the smallest value of the samples key when they sweep it; all of them otherwise.

        Sample values are ordered as numbers (the typed table's text read by
        :func:`pandas.to_numeric`); a value that is not a number comes after every number.
        """
        if not self.sweeps_samples(runs):
            return list(runs)
        samples = self.settings.samples
        numbers = pd.to_numeric(self.table[samples], errors="coerce").fillna(math.inf)
        order = dict(zip(self.table["run"], numbers, strict=True))
        first = min(order[r.name] for r in runs)
        return [r for r in runs if order[r.name] == first]


def _config(trace_meta: dict[str, Any]) -> RunConfig | None:
    try:
        return RunConfig.model_validate(trace_meta.get("config", {}))
    except ValidationError:
        return None


def load_results(root: str | Path, settings: ReportSpec | None = None, plots: bool = True) -> ResultsData:
    """Read a results folder: typed rows, metadata, notes and each run's plot data.

    The plot data is read as stored; :func:`redqp.report.render.render_report` refreshes it from
    the traces first when they are present. ``settings`` default to the ones stored in
    ``plotdata/report.json``, else to :class:`~redqp.config.report_spec.ReportSpec`'s defaults.
    With ``plots=False`` the plot data is not read (the runs have no trace and no summary).

    Raises:
        ResultsError: There is no ``results.csv``, a column is missing, or a file is unreadable.
    """
    store = ResultsStore(root)
    if not store.results_csv.is_file():
        raise ResultsError(f"{store.root}: no results.csv; run `redqp run CONFIG --out {store.root}` first")
    rows = store.read_rows()
    missing = [c for c in COLUMNS if c not in store.columns() and c not in OPTIONAL]
    if missing:
        raise ResultsError(
            f"{store.results_csv}: columns {missing} are missing; allowed: a results.csv written by `redqp run`"
        )
    if settings is None:
        stored = plotdata.read_settings(store.root)
        try:
            settings = ReportSpec.model_validate(stored) if stored is not None else ReportSpec()
        except ValidationError as exc:
            raise ResultsError(f"{store.root / plotdata.FOLDER / 'report.json'}: {exc}") from None
    table = read_table(store.results_csv)
    stored_plots = plotdata.load(store.root, rows) if plots else plotdata.PlotData({}, {})
    runs = []
    for row, values in zip(rows, table.to_dict("records"), strict=True):
        trace = stored_plots.traces.get(row["run"])
        runs.append(
            RunView(
                row["run"],
                row["experiment"],
                row["method"],
                float(values["alpha"]),
                row,
                trace,
                _config(trace.meta) if trace is not None else None,
                stored_plots.summaries.get(row["run"]),
                values,
            )
        )
    return ResultsData(
        store.root, rows, table, store.columns(), store.read_metadata(), runs, read_notes(store.root), settings
    )


__all__ = ["KNOWN_COLUMNS", "LIMIT_TOLERANCE_DEG", "ResultsData", "load_results", "num"]
