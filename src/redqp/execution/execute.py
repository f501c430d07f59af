"""Run the runs of a plan, serially, in worker processes or on Dask, keeping results as they complete.

Each task of runs is executed where it is sent (:mod:`redqp.execution.tasks`: built, simulated,
its traces saved atomically and its metrics computed, a run that raises an ``error`` row); the
parent rewrites ``results.csv`` after every completed run, so an interrupt keeps everything
finished so far (the run it interrupted is not recorded and reruns on resume).
"""

from __future__ import annotations

import fnmatch
import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from redqp.compose.build import RunSetup, build
from redqp.compose.checks import check_budget, check_run
from redqp.config.comparison import Plan, PlannedRun
from redqp.errors import ConfigError, RedqpError
from redqp.execution.batched import Engine, estimated_cost, plan_tasks
from redqp.execution.dask_executor import run_with_dask
from redqp.execution.tasks import Task, error_row, execute_run, execute_task, row_flags
from redqp.interrupts import Interrupted, ignore_stop_signals, kill_workers, signals_raise
from redqp.resolvers.qp import QPResolver
from redqp.results.store import COVERED_KEYS, ResultsStore
from redqp.status import SEVERITY, RunStatus, primary

__all__ = ["Interrupted", "Outcome", "preflight", "run_plan", "select"]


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


def preflight(plan: Plan, runs: Sequence[PlannedRun], *, strict: bool = False) -> list[str]:
    """Build and check every run once, so that bad settings stop everything before any run.

    Only redqp's own errors count here (a wrong joint name, a cost the robot cannot serve, ...);
    other exceptions (for example a method whose module is missing) are left for the run
    itself, where they become error rows. The control-aware checks of
    :mod:`redqp.compose.checks` give warnings; ``strict`` turns those of level ``"refuse"`` into
    errors. A trace over the memory budget is refused always.

    Returns:
        The warnings, one line each: ``<file>: run '<name>' (and N more): <key path>: <what>``
        (one line for every run with the same finding).

    Raises:
        ConfigError: ``<file>: run '<name>': <what is wrong>`` (no run name for a run config file).
    """
    found: dict[str, list[str]] = {}  # "<key path>: <what>" -> the runs it applies to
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
        budget = check_budget(setup)
        for finding in [*check_run(setup), *budget]:
            line = f"{plan.source}: {where}{finding.key}: {finding.message}"
            if finding.level == "refuse" and (strict or finding in budget):
                raise ConfigError(line)
            found.setdefault(f"{finding.key}: {finding.message}", []).append(run.name)
    warnings = []
    for what, names in found.items():
        if plan.is_comparison:
            more = f" (and {len(names) - 1} more)" if len(names) > 1 else ""
            what = f"run {names[0]!r}{more}: {what}"
        warnings.append(f"{plan.source}: {what}")
    return warnings


def probe_outer_loop(setup: RunSetup) -> str | None:
    """Solve the first QP step once; a backend that raises means its settings are wrong.

    Backends reject unknown or ill-typed settings only when called, and the QP outer loop then
    falls back at every step; one solve at the initial configuration finds that before any run.

    Returns:
        The problem in words, or ``None`` when the step did not fail that way (including methods
        without a backend, and QPs that are merely infeasible at the start: those are results).
    """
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
    #: Primary status of every selected run (run and skipped), by run name.
    statuses: dict[str, RunStatus]

    def counts(self) -> dict[RunStatus, int]:
        """How many runs have each primary status, most severe last (``ok`` first)."""
        order = [*reversed(SEVERITY)]
        found = list(self.statuses.values())
        return {s: found.count(s) for s in order if s in found}


def _bind(callback: Callable[[PlannedRun, int, int], Any], run: PlannedRun) -> Callable[[int, int], Any]:
    return lambda step, steps: callback(run, step, steps)


def _stop(
    pool: ProcessPoolExecutor,
    futures: dict[Future[list[dict[str, Any]]], Task],
    recorded: set[str],
    record: Callable[[dict[str, Any]], None],
) -> None:
    """Kill the workers, keep the rows of tasks they finished, and wait for them to exit."""
    processes = kill_workers(pool)
    for future in futures:  # finished in a worker, not yet recorded here
        if future.done() and not future.cancelled() and future.exception() is None:
            for row in future.result():
                if row["run"] not in recorded:
                    record(row)
    for process in processes:
        process.join(timeout=10.0)
    pool.shutdown(wait=True, cancel_futures=True)  # joins its threads: its queues and locks are released


def run_plan(
    plan: Plan,
    store: ResultsStore,
    selected: Sequence[PlannedRun],
    *,
    jobs: int = 1,
    rerun: bool = False,
    executor: str = "local",
    scheduler: str | None = None,
    engine: Engine = "batched",
    on_start: Callable[[int, int], Any] | None = None,
    progress: Callable[[int], Any] | None = None,
    run_progress: Callable[[PlannedRun, int, int], Any] | None = None,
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
            :func:`redqp.execution.dask_executor.run_with_dask`; ``jobs`` is then the number of
            workers of the ``LocalCluster`` it starts when no ``scheduler`` is given).
        scheduler: The Dask scheduler's address, for ``executor="dask"``.
        engine: ``"batched"``: runs that can step together do, on the batched engine (see
            :mod:`redqp.execution.batched`; tasks of a worker pool are then batches); ``"serial"``:
            every run on its own loop. The Dask executor's tasks are the same batches.
        on_start: Called with the numbers of runs to run and skipped, before the first run.
        progress: Called with the number of runs finished so far, after each one.
        run_progress: Called as ``run_progress(run, step, steps)`` every 100 control steps of a
            run simulated in this process (one job, or a single run to do).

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
    outcome = Outcome([], skipped, [], {name: primary(row_flags(stored[name])) for name in skipped})
    if on_start is not None:
        on_start(len(todo), len(skipped))

    def record(row: dict[str, Any]) -> None:
        rows[row["run"]] = row
        outcome.ran.append(row["run"])
        status = outcome.statuses[row["run"]] = RunStatus(row["status"])
        if status is not RunStatus.OK:
            outcome.failed.append(row["run"])
        flush()
        if progress is not None:
            progress(len(outcome.ran))

    args = [(r, str(store.trace_path(r.file_stem)), store.relative(store.trace_path(r.file_stem))) for r in todo]
    by_name = {a[0].name: a for a in args}
    with signals_raise():
        planned = plan_tasks(todo, engine, jobs)
        if jobs > 1:  # the longest first, so that the workers finish together (rows keep the plan's order)
            planned.sort(key=estimated_cost, reverse=True)
        tasks: list[Task] = [[by_name[r.name] for r in task] for task in planned]
        if executor == "dask":
            run_with_dask(tasks, record, scheduler=scheduler, workers=jobs)
            return outcome
        if jobs <= 1 or len(tasks) <= 1:
            try:
                for task in tasks:
                    if len(task) == 1 and run_progress is not None:
                        run, path, ref = task[0]
                        record(execute_run(run, Path(path), ref, _bind(run_progress, run)))
                        continue
                    for row in execute_task(task):
                        record(row)
            except BaseException:
                store.remove_temporaries()  # the traces the interrupted task was writing
                raise
            return outcome
        context = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(
            max_workers=min(jobs, len(tasks)), mp_context=context, initializer=ignore_stop_signals
        )
        futures: dict[Future[list[dict[str, Any]]], Task] = {}
        try:
            futures.update({pool.submit(execute_task, task): task for task in tasks})
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in sorted(done, key=lambda f: futures[f][0][0].name):
                    try:
                        finished = future.result()
                    except Exception as exc:  # the worker process died (killed, out of memory)
                        finished = [error_row(run, exc) for run, _, _ in futures[future]]
                    for row in finished:
                        record(row)
        except BaseException:
            _stop(pool, futures, set(outcome.ran), record)
            store.remove_temporaries()  # files a terminated worker was writing
            raise
        pool.shutdown(wait=True)
    return outcome
