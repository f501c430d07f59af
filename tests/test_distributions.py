"""The report's distributions and execution sections on small hand-made results tables."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from redqp.config.comparison import ReportSpec
from redqp.report.blocks import FigureBlock, Paragraph, Table
from redqp.report.data import ResultsData
from redqp.report.distributions import distributions_section, ecdf_steps, quantiles, samples_of, status_counts
from redqp.report.execution import duration_text, execution_section
from redqp.status import RunStatus

OK, LOST, LIMIT, DIVERGED = RunStatus.OK, RunStatus.LOST_TRACKING, RunStatus.LIMIT_VIOLATED, RunStatus.DIVERGED


def _table() -> pd.DataFrame:
    """Two methods × two α × six seeds of one experiment, in plan order (method, then α, then seed).

    pseudoinverse at α = −20: max errors 1 … 5 mm and one diverged run (100 mm, to be left out),
    violations 0, 0, 0.5, 1, 2 deg; every other group: 2 mm and no violation, all ok.
    """
    rows = []
    pinv = [
        (OK, 1.0, 0.0),
        (OK, 2.0, 0.0),
        (LOST, 3.0, 0.5),
        (OK, 4.0, 1.0),
        (LIMIT, 5.0, 2.0),
        (DIVERGED, 100.0, 50.0),
    ]
    for method in ("pseudoinverse", "qp"):
        for alpha in (-20.0, 0.0):
            for seed in range(6):
                status, error_mm, violation_deg = (
                    pinv[seed] if (method, alpha) == ("pseudoinverse", -20.0) else (OK, 2.0, 0.0)
                )
                rows.append(
                    {
                        "run": f"model_10/{method}/alpha={alpha:g}/seed={seed}",
                        "experiment": "model_10",
                        "method": method,
                        "alpha": alpha,
                        "status": status,
                        "flags": frozenset({status}) - {OK},
                        "max_error": error_mm * 1e-3,
                        "rms_error": 0.5 * error_mm * 1e-3,
                        "cost_final": 0.03,
                        "max_limit_violation": math.radians(violation_deg),
                        "wall_s": 1.0 + seed,
                        "seed": str(seed),
                    }
                )
    return pd.DataFrame(rows)


def _data(table: pd.DataFrame, metadata: dict[str, object] | None = None, **report: object) -> ResultsData:
    return ResultsData(
        Path("."), [], table, list(table.columns), metadata or {}, [], {}, ReportSpec.model_validate(report)
    )


def test_quantiles_are_linear_between_order_statistics() -> None:
    """Q(p) of 1 … 5: min 1, 5 % 1.2, median 3, 95 % 4.8, max 5 (h = (n − 1) p); NaN skipped; none: NaN."""
    got = quantiles([5.0, 1.0, math.nan, 3.0, 2.0, 4.0], [0.0, 0.05, 0.5, 0.95, 1.0])
    assert got == pytest.approx([1.0, 1.2, 3.0, 4.8, 5.0], rel=1e-12)
    assert np.isnan(quantiles([math.nan], [0.5])).all()


def test_status_counts_keep_every_status_in_order() -> None:
    """Counts per status, ok first then from the mildest to the most severe, zeros kept."""
    counts = status_counts([LOST, OK, OK, DIVERGED])
    assert list(counts) == [
        OK,
        RunStatus.SOLVER_DEGRADED,
        LIMIT,
        LOST,
        RunStatus.COLLIDED,
        DIVERGED,
        RunStatus.ERROR,
    ]
    assert list(counts.values()) == [2, 0, 0, 1, 0, 1, 0]


def test_ecdf_steps() -> None:
    """Linear axis: from 0 at the smallest value up by 1/n; log axis: zeros give the curve's start height."""
    x, y = ecdf_steps(np.array([3.0, 1.0, 2.0]))
    assert x.tolist() == [1.0, 1.0, 2.0, 3.0]
    assert y == pytest.approx([0.0, 1 / 3, 2 / 3, 1.0])
    x, y = ecdf_steps(np.array([0.0, 1e-2, 0.0, 1e-3]), left=1e-4)
    assert x.tolist() == [1e-4, 1e-3, 1e-2]
    assert y.tolist() == [0.5, 0.75, 1.0]


def test_groups_leave_out_incomplete_runs_and_count_them() -> None:
    """A group per α and method (α first); the diverged run is counted but not in the values, which are in deg."""
    samples = samples_of(_table(), [], ["max_error", "max_limit_violation"])
    assert [(s.alpha, s.method) for s in samples] == [
        (-20.0, "pseudoinverse"),
        (-20.0, "qp"),
        (0.0, "pseudoinverse"),
        (0.0, "qp"),
    ]
    pinv = samples[0]
    assert pinv.values["max_error"] == pytest.approx([1e-3, 2e-3, 3e-3, 4e-3, 5e-3])
    assert pinv.values["max_limit_violation"] == pytest.approx([0.0, 0.0, 0.5, 1.0, 2.0])
    assert len(pinv.statuses) == 6


def _tables(blocks: list[object]) -> list[Table]:
    return [b for b in blocks if isinstance(b, Table)]


def test_distribution_section_tables() -> None:
    """The quantile table of max_error [m] and of the violation [deg], and the runs per status."""
    blocks = distributions_section(_data(_table(), distributions={"metrics": ["max_error", "max_limit_violation"]}))
    errors, violations, statuses = _tables(blocks)
    assert errors.headers == ("experiment", "α", "method", "runs", "min", "5 %", "median", "95 %", "max")
    assert errors.rows[0] == ("model_10", "-20", "pseudoinverse", "5", "0.001", "0.0012", "0.003", "0.0048", "0.005")
    assert errors.rows[1] == ("model_10", "-20", "qp", "6", *["0.002"] * 5)
    assert violations.rows[0][3:] == ("5", "0", "0", "0.5", "1.8", "2")
    assert statuses.headers == (
        "experiment",
        "α",
        "method",
        "runs",
        "`ok`",
        "`limit_violated`",
        "`lost_tracking`",
        "`diverged`",
    )
    assert statuses.rows[0] == ("model_10", "-20", "pseudoinverse", "6", "3", "1", "1", "1")
    assert statuses.rows[3] == ("model_10", "0", "qp", "6", "6", "0", "0", "0")
    assert statuses.caption.endswith("no run is `solver_degraded`, `collided`, `error`.")
    figures = [b for b in blocks if isinstance(b, FigureBlock)]
    assert [f.path for f in figures] == [
        "figures/distribution_max_error.png",
        "figures/distribution_max_limit_violation.png",
    ]
    assert "x on a log scale" not in figures[0].caption  # 1 … 5 mm: less than two decades
    sentences = [b.text for b in blocks if isinstance(b, Paragraph) and b.text.startswith("Medians")]
    assert sentences[0] == (
        "Medians range from 0.002 m (model_10, α = -20: qp; model_10, α = 0: every method) "
        "to 0.003 m (model_10, α = -20: pseudoinverse)."
    )


def test_status_table_counts_flags_under_a_more_severe_status() -> None:
    """A lost_tracking run that also left its range: counted once by status, and in a flagged column."""
    table = _table()
    table["flags"] = [f | {LIMIT} if s is LOST else f for f, s in zip(table["flags"], table["status"], strict=True)]
    statuses = _tables(distributions_section(_data(table)))[-1]
    assert statuses.headers[4:] == (
        "`ok`",
        "`limit_violated`",
        "`lost_tracking`",
        "`diverged`",
        "flagged `limit_violated`",
    )
    assert statuses.rows[0][3:] == ("6", "3", "1", "1", "1", "2")
    assert "a *flagged* column counts every run that carries that flag" in statuses.caption


def test_custom_quantiles_and_no_seed_axis() -> None:
    """The quantiles option chooses the columns; without a swept seed the section shows nothing."""
    blocks = distributions_section(_data(_table(), distributions={"metrics": ["rms_error"], "quantiles": [0.25, 1]}))
    table = _tables(blocks)[0]
    assert table.headers[3:] == ("runs", "25 %", "max")
    assert table.rows[0][3:] == ("5", "0.001", "0.0025")
    single = _table()
    single = single[single["seed"] == "0"]
    assert distributions_section(_data(single)) == []


def test_execution_section_throughput() -> None:
    """Runs/s and steps/s from the execution record; Σ wall_s / wall time; the engine when recorded."""
    table = _table()
    record = {"runs": 24, "wall_s": 42.0, "control_steps": 240000, "jobs": 2, "executor": "local"}
    blocks = execution_section(_data(table, {"execution": record, "engine": "per-run"}))
    rows = dict(_tables(blocks)[0].rows)
    assert rows["throughput [runs/s]"] == "0.571"
    assert rows["throughput [simulated control steps/s]"] == "5,714"
    assert rows["runs in progress on average (Σ wall_s / wall time)"] == "2"  # Σ wall_s = 4 × 21 s
    assert rows["engine"] == "per-run"
    assert isinstance(blocks[1], Paragraph)
    assert "simulated all runs in 42 s of wall time with 2 worker processes (local executor)" in blocks[1].text


def test_execution_section_without_record() -> None:
    """Older metadata: the section says the throughput is unknown and gives Σ and max of wall_s."""
    blocks = execution_section(_data(_table()))
    assert isinstance(blocks[1], Paragraph)
    text = blocks[1].text
    assert "does not record the wall time" in text
    assert "add up to 1 min 24 s, the longest 6 s" in text
    assert dict(_tables(blocks)[0].rows)["engine"] == "not recorded in metadata.json"


def test_duration_text() -> None:
    assert [duration_text(s) for s in (42.123, 843.4, 7500.0)] == ["42.1 s", "14 min 3 s", "2 h 5 min"]
