"""One task of a plan run where it is sent (this process, a worker process, a Dask worker): its rows.

A task is one run on the per-run engine or a batch on the batched engine. Each run is built
from its config, simulated, its trace saved atomically and its metrics computed; a run that
raises becomes a row with status ``error`` and the message as its detail instead of stopping the
others; every other row carries the statuses its metrics earn
(:func:`redqp.results.metrics.judge`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from redqp.batched import simulate_batch
from redqp.compose.build import build, describe_setup
from redqp.compose.build import run as simulate_config
from redqp.config.plan import PlannedRun
from redqp.config.schema import setting_name
from redqp.errors import RedqpError
from redqp.resolvers.methods import method_spec
from redqp.results.metrics import RunMetrics, compute_metrics, judge
from redqp.results.store import COVERED_KEYS
from redqp.results.traces import save_trace
from redqp.simulation.trace import Trace
from redqp.status import RunStatus, format_flags, parse_flags, primary

__all__ = ["Task", "base_row", "error_row", "execute_batch", "execute_run", "execute_task", "finished_row", "row_flags"]


def base_row(run: PlannedRun) -> dict[str, Any]:
    """The columns of a row known before the run: names, settings, swept parameters."""
    oc = run.config.outer
    row: dict[str, Any] = {
        "run": run.name,
        "experiment": run.experiment,
        "method": setting_name(oc.method),
        "solver": setting_name(oc.solver) if method_spec(oc.method).takes_solver else "",
        "alpha": float(oc.alpha),
        "cost": setting_name(oc.cost),
        "transient_s": float(run.config.transient),
        "config_hash": run.config_hash,
    }
    for key, value in run.params.items():
        if key not in COVERED_KEYS:
            row[key] = value
    return row


def _status_columns(flags: frozenset[RunStatus], detail: str) -> dict[str, str]:
    return {"status": primary(flags).value, "flags": format_flags(flags), "detail": " ".join(detail.split())}


def row_flags(row: dict[str, Any]) -> frozenset[RunStatus]:
    """The statuses of a ``results.csv`` row (rows written before the ``flags`` column: its status word)."""
    text = str(row.get("flags") or str(row.get("status", "")).partition(":")[0])
    return parse_flags(text)


def error_row(run: PlannedRun, exc: BaseException, wall_s: float = math.nan) -> dict[str, Any]:
    """The row of a run that raised ``exc``: status ``error``, the message as detail, no metrics, no trace."""
    text = str(exc) if isinstance(exc, RedqpError) else f"{type(exc).__name__}: {exc}"
    row = base_row(run)
    row.update(RunMetrics.empty().as_dict())
    row.update(_status_columns(frozenset({RunStatus.ERROR}), text), wall_s=wall_s, engine="", trace="")
    return row


def execute_run(
    run: PlannedRun, trace_path: Path, trace_ref: str, progress: Callable[[int, int], Any] | None = None
) -> dict[str, Any]:
    """Build, simulate, save the trace of and measure one run; never raises for a bad run.

    Only :class:`~redqp.interrupts.Interrupted` (not an :class:`Exception`) passes through: the
    interrupted run then has no row at all.

    Args:
        run: The run.
        trace_path: Where to save its trace.
        trace_ref: The trace's path as written in the row (relative to the results folder).
        progress: Called as ``progress(step, steps)`` during the simulation (every 100 steps).

    Returns:
        The run's ``results.csv`` row.
    """
    start = time.perf_counter()
    try:
        trace = simulate_config(run.config, progress=progress)
    except Exception as exc:  # a failed run is a row, not a crash
        return error_row(run, exc, time.perf_counter() - start)
    return measured_row(run, trace, trace_path, trace_ref, "serial", lambda: time.perf_counter() - start)


def measured_row(
    run: PlannedRun, trace: Trace, path: Path, ref: str, engine: str, wall_s: Callable[[], float]
) -> dict[str, Any]:
    """Save the simulated ``trace`` of ``run`` to ``path``, measure and judge it: its row (an error row if that fails).

    ``wall_s()`` gives the row's wall time [s] once the row is measured; ``engine`` names the
    engine that stepped the run (``serial``, ``batched``).
    """
    try:
        save_trace(trace, path)
        metrics = compute_metrics(trace, run.config.transient)
    except Exception as exc:  # a failed run is a row, not a crash
        return error_row(run, exc, wall_s())
    flags, detail = judge(metrics, run.config, trace.status, trace.detail, trace.meta.get("collision"))
    return finished_row(run, metrics, flags, detail, wall_s(), ref, engine)


def finished_row(
    run: PlannedRun, metrics: RunMetrics, flags: frozenset[RunStatus], detail: str, wall_s: float, trace_ref: str,
    engine: str,
) -> dict[str, Any]:  # fmt: skip
    """The row of a run that was simulated: its metrics, statuses, wall time [s], trace and engine."""
    row = base_row(run)
    row.update(metrics.as_dict())
    row.update(_status_columns(flags, detail), wall_s=wall_s, engine=engine, trace=trace_ref)
    return row


#: One task: runs with their trace paths and the paths as the rows write them.
Task = list[tuple[PlannedRun, str, str]]


def execute_task(task: Task) -> list[dict[str, Any]]:
    """The rows of a task: one run on the per-run engine, or a batch on the batched engine."""
    return execute_batch([t[0] for t in task], [Path(t[1]) for t in task], [t[2] for t in task])


def execute_batch(
    runs: Sequence[PlannedRun], trace_paths: Sequence[Path], trace_refs: Sequence[str]
) -> list[dict[str, Any]]:
    """Build the runs of one task, simulate them in lockstep, save their traces and measure them.

    A run that cannot be built is an error row and leaves the batch; a batch of one, or one the
    batched engine refuses or fails on, runs on the per-run engine, run by run (so that a run
    that raises is an error row of its own). Each row's ``wall_s`` is its share of the
    batch's wall time.

    Returns:
        The rows, in the order of ``runs``.
    """
    if len(runs) == 1:
        return [execute_run(runs[0], trace_paths[0], trace_refs[0])]
    start = time.perf_counter()
    rows: dict[str, dict[str, Any]] = {}
    built = []
    for run, path, ref in zip(runs, trace_paths, trace_refs, strict=True):
        try:
            built.append((run, path, ref, build(run.config)))
        except Exception as exc:  # a failed run is a row, not a crash
            rows[run.name] = error_row(run, exc)
    first = runs[0].config
    try:
        traces = simulate_batch(
            [b[3] for b in built], first.duration, first.control_period,
            transient=[b[0].config.transient for b in built], every=first.trace.every,
        )  # fmt: skip
    except Exception:  # not steppable together after all: one at a time, each failing alone
        return [
            rows.get(run.name) or execute_run(run, path, ref)
            for run, path, ref in zip(runs, trace_paths, trace_refs, strict=True)
        ]
    share = (time.perf_counter() - start) / len(runs)
    for (run, path, ref, setup), trace in zip(built, traces, strict=True):
        describe_setup(trace, setup, engine="batched")
        rows[run.name] = measured_row(run, trace, path, ref, "batched", lambda: share)
    return [rows[run.name] for run in runs]
