"""Run the runs of a plan as Dask tasks: on a running cluster, or on a ``LocalCluster`` here.

One task is one run, keyed ``redqp-run-<config hash>``, or a batch of runs for the batched
engine, keyed by the hash of its runs' config hashes: runs with the same config are computed once,
and a task computed twice (a retry) gives the same result. The worker simulates and measures the
runs (:func:`redqp.execution.tasks.execute_task`, into a temporary folder of its own) and returns
the rows together with the bytes of the trace files; only this process, the driver,
writes into the results folder, so the workers need no access to its filesystem. A worker that
is lost (killed, out of memory, its machine gone) loses nothing: the scheduler reschedules its
tasks on the others (``distributed.scheduler.allowed-failures``, default 3; past that the run
becomes an error row). Rows are recorded in the order the tasks finish.

Dask is the optional extra ``redqp[dask]``; nothing here is imported without it.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import logging
import signal
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from redqp.config.plan import PlannedRun
from redqp.errors import ExecutorError
from redqp.execution.tasks import base_row, error_row, execute_task
from redqp.results.store import atomic_write

if TYPE_CHECKING:
    from distributed import Client

#: The message when ``--executor dask`` is asked for without Dask installed.
MISSING_DASK = "--executor dask needs Dask, which is not installed; install it with: pip install 'redqp[dask]'"

#: How long to wait for a scheduler given by ``--scheduler`` [s].
CONNECT_TIMEOUT_S = 10.0

#: How long, after an interrupt, to wait for each run that finished but is not yet recorded [s].
COLLECT_TIMEOUT_S = 5.0

#: Dask settings of the ``LocalCluster``'s workers: no statistical profiler, whose thread samples
#: every 10 ms and takes the GIL from the simulation's Python loop.
LOCAL_WORKER_CONFIG = {"distributed.worker.profile.enabled": False}

#: One run to do: the run, its trace path on the driver, and its trace path as written in its row.
RunArgs = tuple[PlannedRun, str, str]
Row = dict[str, Any]


def check_executor(executor: str, scheduler: str | None) -> None:
    """Refuse an executor that cannot run, before anything is written.

    Raises:
        ExecutorError: ``--scheduler`` without ``--executor dask``, or Dask is not installed.
    """
    if executor != "dask":
        if scheduler is not None:
            raise ExecutorError(f"--scheduler {scheduler}: only with --executor dask")
        return
    if importlib.util.find_spec("distributed") is None:
        raise ExecutorError(MISSING_DASK)


def run_remote(members: Sequence[tuple[PlannedRun, str]]) -> list[tuple[Row, bytes | None]]:
    """The task: execute a run, or a batch of runs, on a worker; return each row and trace file's bytes.

    The traces are written into a temporary folder of the worker and read back, so the driver
    stores exactly the files the local executor would have written.

    Args:
        members: The runs with their trace references (as the rows write them).

    Returns:
        Per run, its row and its ``.npz`` bytes (``None`` for a run that failed before saving a trace).
    """
    with tempfile.TemporaryDirectory(prefix="redqp-") as folder:
        paths = [Path(folder) / f"trace{i}.npz" for i in range(len(members))]
        rows = execute_task([(run, str(path), ref) for (run, ref), path in zip(members, paths, strict=True)])
        return [(row, path.read_bytes() if path.is_file() else None) for row, path in zip(rows, paths, strict=True)]


def task_key(runs: Sequence[PlannedRun]) -> str:
    """The Dask key of a task: the same for every task of runs with the same configs."""
    if len(runs) == 1:
        return f"redqp-run-{runs[0].config_hash}"
    digest = hashlib.sha256(" ".join(r.config_hash for r in runs).encode()).hexdigest()[:16]
    return f"redqp-batch-{digest}"


def run_with_dask(
    tasks: Sequence[Sequence[RunArgs]],
    record: Callable[[Row], None],
    *,
    scheduler: str | None,
    workers: int,
) -> None:
    """Run ``tasks`` on Dask, saving each trace and calling ``record`` with its row as it finishes.

    A task is one run or a batch of runs for the batched engine (see
    :func:`redqp.execution.batched.plan_tasks`); runs of one task with equal configs are computed
    once, and tasks with equal keys once.

    Args:
        tasks: The runs, as ``(run, trace path, trace reference)``, by task.
        record: Called with each finished run's row (after its trace is saved), in this process.
        scheduler: Address of a running scheduler (``tcp://HOST:PORT``); ``None`` starts a
            ``LocalCluster`` of ``workers`` processes with one thread each, closed at the end.
        workers: Worker processes of the ``LocalCluster`` (unused with ``scheduler``).

    Raises:
        ExecutorError: The scheduler cannot be reached, or Dask is not installed.
        Interrupted: SIGINT or SIGTERM (raised by the caller's handler); the runs finished
            before it are recorded and the cluster is closed first. Any other exception from
            the driver's side is handled the same way.
    """
    if not tasks:
        return
    try:
        from distributed import as_completed
    except ImportError:
        raise ExecutorError(MISSING_DASK) from None
    # per task key: the distinct configs computed, and every run that takes each one's result
    groups: dict[str, list[list[RunArgs]]] = {}
    for task in tasks:
        by_hash: dict[str, list[RunArgs]] = {}
        for args in task:
            by_hash.setdefault(args[0].config_hash, []).append(args)
        key = task_key([members[0][0] for members in by_hash.values()])
        if key in groups:
            for taken, members in zip(groups[key], by_hash.values(), strict=True):
                taken.extend(members)
        else:
            groups[key] = list(by_hash.values())
    recorded: set[str] = set()

    def keep(key: str, results: Sequence[tuple[Row, bytes | None]]) -> None:
        for (row, data), members in zip(results, groups[key], strict=True):
            for run, path, ref in members:
                if data is not None:
                    atomic_write(Path(path), data)
                record({**row, **base_row(run), "trace": ref if data is not None else ""})
        recorded.add(key)

    with _connect(scheduler, workers) as client:
        futures = [
            client.submit(run_remote, [(m[0][0], m[0][2]) for m in members], key=key) for key, members in groups.items()
        ]
        try:
            for future in as_completed(futures):
                key = str(future.key)
                if future.status == "error":  # the task failed on every worker it was given to
                    keep(key, [(error_row(m[0][0], future.exception()), None) for m in groups[key]])
                else:  # no except here: an interrupt while fetching must propagate
                    keep(key, future.result())
                future.release()
        except BaseException:
            for future in futures:  # finished on a worker, not yet recorded here
                key = str(future.key)
                if key not in recorded and future.status == "finished":
                    with contextlib.suppress(Exception):
                        keep(key, future.result(timeout=COLLECT_TIMEOUT_S))
            client.cancel([f for f in futures if str(f.key) not in recorded])
            raise


@contextlib.contextmanager
def _connect(scheduler: str | None, workers: int) -> Iterator[Client]:
    """A client of ``scheduler``, or of a new ``LocalCluster``; both closed on exit."""
    import dask
    from distributed import Client, LocalCluster, WorkerPlugin

    class IgnoreStopSignals(WorkerPlugin):
        """The ``LocalCluster``'s workers ignore SIGINT and SIGTERM.

        Ctrl-C, or a SIGTERM sent to the whole process group, then reaches the driver alone,
        which records every finished run before it closes the cluster (as the local executor's
        workers do). Registered on the scheduler, so a worker the nanny restarts gets it too.
        """

        def setup(self, worker: object) -> None:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)

    if scheduler is None:
        with dask.config.set(LOCAL_WORKER_CONFIG):  # the nannies hand it to the workers they start
            cluster = LocalCluster(
                n_workers=max(workers, 1),
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.CRITICAL,  # failures are rows; shutdown noise is not news
            )
        try:
            with Client(cluster) as client:
                client.register_plugin(IgnoreStopSignals(), name="redqp-ignore-stop-signals")
                yield client
        finally:
            cluster.close()
        return
    try:
        remote = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ExecutorError(
            f"--scheduler {scheduler}: cannot connect ({' '.join(str(exc).split())}); "
            "allowed: the address of a running Dask scheduler, e.g. tcp://HOST:8786"
        ) from None
    with remote:
        yield remote
