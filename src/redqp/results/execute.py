"""Run the runs of a plan, serially or in worker processes, keeping results as they complete.

Each run is built from its config, simulated, its trace saved atomically and its metrics
computed in one worker; the parent rewrites ``results.csv`` after every completed run, so an
interrupt keeps everything finished so far. A run that raises becomes a row with status
``error: <message>`` instead of stopping the others.
"""

from __future__ import annotations

import contextlib
import fnmatch
import math
import multiprocessing
import signal
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

import numpy as np

from redqp.config.comparison import Plan, PlannedRun
from redqp.config.loader import SOLVER_METHODS
from redqp.errors import ConfigError, RedqpError
from redqp.results.metrics import RunMetrics, compute_metrics
from redqp.results.store import COVERED_KEYS, ResultsStore

if TYPE_CHECKING:
    from redqp.config.build import RunSetup


class Interrupted(Exception):  # noqa: N818 (a signal, not an error)
    """SIGINT or SIGTERM arrived while runs were in progress."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        """128 + signal number: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + self.signum


def base_row(run: PlannedRun) -> dict[str, Any]:
    """The columns of a row known before the run: names, settings, swept parameters."""
    oc = run.config.outer
    row: dict[str, Any] = {
        "run": run.name,
        "experiment": run.experiment,
        "method": oc.method,
        "solver": oc.solver if oc.method in SOLVER_METHODS else "",
        "alpha": float(oc.alpha),
        "cost": oc.cost or "",
        "transient_s": float(run.config.transient),
        "config_hash": run.config_hash,
    }
    for key, value in run.params.items():
        if key not in COVERED_KEYS:
            row[key] = value
    return row


def error_row(run: PlannedRun, exc: BaseException, wall_s: float = math.nan) -> dict[str, Any]:
    """The row of a run that raised ``exc``: status ``error: <message>``, no metrics, no trace."""
    text = str(exc) if isinstance(exc, RedqpError) else f"{type(exc).__name__}: {exc}"
    nan = math.nan
    row = base_row(run)
    row.update(RunMetrics(nan, nan, nan, nan, nan, nan, nan, 0, nan, nan, 0.0).as_dict())
    row.update(status="error: " + " ".join(text.split()), wall_s=wall_s, trace="")
    return row


def execute_run(run: PlannedRun, trace_path: Path, trace_ref: str) -> dict[str, Any]:
    """Build, simulate, save the trace of and measure one run; never raises for a bad run.

    Args:
        run: The run.
        trace_path: Where to save its trace.
        trace_ref: The trace's path as written in the row (relative to the results folder).

    Returns:
        The run's ``results.csv`` row.
    """
    from redqp.config.build import run as simulate_config

    row = base_row(run)
    start = time.perf_counter()
    try:
        trace = simulate_config(run.config)
        trace.save(trace_path)
    except Exception as exc:  # a failed run is a row, not a crash
        return error_row(run, exc, time.perf_counter() - start)
    row.update(compute_metrics(trace, run.config.transient).as_dict())
    row.update(status=trace.status, wall_s=time.perf_counter() - start, trace=trace_ref)
    return row


def select(plan: Plan, patterns: Sequence[str] | None) -> list[PlannedRun]:
    """The runs named by ``--only`` patterns (run names, globs, or experiment names).

    Raises:
        ConfigError: A pattern matches no run.
    """
    if not patterns:
        return list(plan.runs)
    chosen: list[PlannedRun] = []
    for pattern in patterns:
        hits = [
            r
            for r in plan.runs
            if fnmatch.fnmatchcase(r.name, pattern) or r.experiment == pattern or r.name.startswith(pattern + "/")
        ]
        if not hits:
            examples = ", ".join(plan.names()[:3]) + (", ..." if len(plan.runs) > 3 else "")
            raise ConfigError(
                f"{plan.source}: --only {pattern!r} matches no run; "
                f"allowed: run names, glob patterns or experiment names, e.g. {examples}"
            )
        chosen.extend(r for r in hits if r not in chosen)
    return [r for r in plan.runs if r in chosen]


def preflight(plan: Plan, runs: Sequence[PlannedRun]) -> None:
    """Build every run once, so that inconsistent settings stop everything before any run.

    Only redqp's own errors count here (a wrong joint name, a cost the robot cannot serve, ...);
    other exceptions (for example a method whose module is missing) are left for the run
    itself, where they become error rows.

    Raises:
        ConfigError: ``<file>: run '<name>': <what is wrong>`` (no run name for a run config file).
    """
    from redqp.config.build import build

    for run in runs:
        where = f"run {run.name!r}: " if plan.is_comparison else ""
        try:
            setup = build(run.config)
            problem = probe_outer_loop(setup)
        except RedqpError as exc:
            raise ConfigError(f"{plan.source}: {where}{exc}") from None
        except Exception:  # reported by the run itself, as an error row
            continue
        if problem is not None:
            raise ConfigError(f"{plan.source}: {where}{problem}")


def probe_outer_loop(setup: RunSetup) -> str | None:
    """Solve the first QP step once; a backend that raises means its settings are wrong.

    Backends reject unknown or ill-typed settings only when called, and the QP outer loop then
    falls back at every step; one solve at the initial configuration finds that before any run.

    Returns:
        The problem in words, or ``None`` when the step did not fail that way (including methods
        without a backend, and QPs that are merely infeasible at the start: those are results).
    """
    from redqp.resolvers.qp import QPResolver

    resolver = setup.resolver
    if not isinstance(resolver, QPResolver):
        return None
    state = setup.robot.kinematics(setup.q0)
    step = resolver.resolve(state, setup.trajectory.sample(0.0), np.zeros(setup.robot.n))
    error = resolver.last_error
    resolver.reset()
    if step.status != "fallback:solver_error":
        return None
    key = "outer.solver_settings" if setup.config.outer.solver_settings else "outer.solver"
    return (
        f"{key}: the first outer-loop step failed: {error}; "
        f"allowed: settings that backend {setup.config.outer.solver!r} accepts"
    )


@dataclass
class Outcome:
    """What :func:`run_plan` did."""

    ran: list[str]
    skipped: list[str]
    failed: list[str]


def _ignore_stop_signals() -> None:
    """Worker initializer: the parent handles SIGINT and SIGTERM and stops the workers itself.

    Ctrl-C, or a SIGTERM sent to the whole process group, then reaches the parent alone, which
    records every finished run before it kills the workers; a worker killed on its own would
    turn its run into an error row instead.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


@contextlib.contextmanager
def _signals_raise() -> Iterator[None]:
    def handler(signum: int, frame: FrameType | None) -> None:
        raise Interrupted(signum)

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _worker(run: PlannedRun, trace_path: str, trace_ref: str) -> dict[str, Any]:
    return execute_run(run, Path(trace_path), trace_ref)


def _stop(
    pool: ProcessPoolExecutor,
    futures: dict[Future[dict[str, Any]], PlannedRun],
    recorded: set[str],
    record: Callable[[dict[str, Any]], None],
) -> None:
    """Kill the workers, keep the rows of runs they finished, and wait for them to exit."""
    processes = list(getattr(pool, "_processes", {}).values())
    for process in processes:
        process.kill()  # they ignore SIGINT and SIGTERM (see _ignore_stop_signals)
    for future, run in futures.items():  # finished in a worker, not yet recorded here
        if run.name not in recorded and future.done() and not future.cancelled() and future.exception() is None:
            record(future.result())
    for process in processes:
        process.join(timeout=10.0)
    pool.shutdown(wait=False, cancel_futures=True)


def run_plan(
    plan: Plan,
    store: ResultsStore,
    selected: Sequence[PlannedRun],
    *,
    jobs: int = 1,
    rerun: bool = False,
    executor: str = "local",
    scheduler: str | None = None,
    on_start: Callable[[int, int], Any] | None = None,
    progress: Callable[[int], Any] | None = None,
) -> Outcome:
    """Run the selected runs that are not complete (all of them with ``rerun``), into ``store``.

    The caller holds the store's lock. ``results.csv`` keeps the rows of the plan's runs in plan
    order; rows of runs that are no longer in the plan, or whose config changed, are dropped
    (their trace files are left alone).

    Args:
        plan: The expanded config.
        store: The results folder.
        selected: The runs to bring up to date (see :func:`select`).
        jobs: Worker processes; 1 runs in this process.
        rerun: Recompute complete runs too.
        executor: ``"local"`` (worker processes here) or ``"dask"`` (see
            :func:`redqp.results.dask_executor.run_with_dask`; ``jobs`` is then the number of
            workers of the ``LocalCluster`` it starts when no ``scheduler`` is given).
        scheduler: The Dask scheduler's address, for ``executor="dask"``.
        on_start: Called with the numbers of runs to run and skipped, before the first run.
        progress: Called with the number of runs finished so far, after each one.

    Raises:
        Interrupted: SIGINT or SIGTERM; every run finished before it is kept.
    """
    hashes = {r.name: r.config_hash for r in plan.runs}
    stored = {row["run"]: row for row in store.read_rows() if hashes.get(row["run"]) == row.get("config_hash")}
    rows: dict[str, dict[str, Any]] = dict(stored)
    extra = [k for k in plan.swept if k not in COVERED_KEYS]

    def flush() -> None:
        store.write_rows([rows[r.name] for r in plan.runs if r.name in rows], extra)

    skipped = [r.name for r in selected if not rerun and store.is_complete(stored.get(r.name), r.config_hash)]
    todo = [r for r in selected if r.name not in skipped]
    flush()
    outcome = Outcome([], skipped, [])
    if on_start is not None:
        on_start(len(todo), len(skipped))

    def record(row: dict[str, Any]) -> None:
        rows[row["run"]] = row
        outcome.ran.append(row["run"])
        if str(row["status"]).startswith("error"):
            outcome.failed.append(row["run"])
        flush()
        if progress is not None:
            progress(len(outcome.ran))

    args = [(r, str(store.trace_path(r.file_stem)), store.relative(store.trace_path(r.file_stem))) for r in todo]
    with _signals_raise():
        if executor == "dask":
            from redqp.results.dask_executor import run_with_dask

            run_with_dask(args, record, scheduler=scheduler, workers=jobs)
            return outcome
        if jobs <= 1 or len(todo) <= 1:
            for run, path, ref in args:
                record(execute_run(run, Path(path), ref))
            return outcome
        context = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(
            max_workers=min(jobs, len(todo)), mp_context=context, initializer=_ignore_stop_signals
        )
        futures: dict[Future[dict[str, Any]], PlannedRun] = {}
        try:
            futures.update({pool.submit(_worker, *a): a[0] for a in args})
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in sorted(done, key=lambda f: futures[f].name):
                    try:
                        row = future.result()
                    except Exception as exc:  # the worker process died (killed, out of memory)
                        row = error_row(futures[future], exc)
                    record(row)
        except BaseException:
            _stop(pool, futures, set(outcome.ran), record)
            store.remove_temporaries()  # files a terminated worker was writing
            raise
        pool.shutdown(wait=True)
    return outcome
