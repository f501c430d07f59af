"""The Dask executor gives the local executor's results, survives a lost worker, and says when it cannot run.

The comparisons are short runs of the paper's joint-limit experiment. ``--executor dask`` with no
scheduler runs them on a ``LocalCluster`` of ``--jobs`` worker processes; with ``--scheduler`` on
a cluster the test starts, from which it kills a worker process while that worker is running a
run. Every run must then be in ``results.csv`` exactly once, complete, with its full trace.
"""

from __future__ import annotations

import csv
import logging
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest

from redqp.cli import main
from redqp.execution import dask_executor
from redqp.execution.dask_executor import MISSING_DASK
from redqp.results.traces import load_trace

if TYPE_CHECKING:
    from conftest import RedqpProcess

ROOT = Path(__file__).resolve().parents[1]
#: Columns that are measured on the machine (timings), not computed from the simulation.
TIMINGS = ("wall_s", "solve_time_median_us", "solve_time_p99_us")


def _joint_limits_config() -> Path:
    """The paper's joint-limit run config: packaged with redqp, or in configs/ before it was."""
    for path in (
        ROOT / "src" / "redqp" / "experiments" / "paper_joint_limits.yaml",
        ROOT / "configs" / "paper_joint_limits.yaml",
    ):
        if path.is_file():
            return path
    raise FileNotFoundError("the paper joint-limit config is in neither src/redqp/experiments/ nor configs/")


def _comparison(tmp_path: Path, duration: float, alphas: tuple[float, ...]) -> Path:
    path = tmp_path / "executors.yaml"
    path.write_text(
        "name: executors\n"
        "experiments:\n"
        "  joint_limits:\n"
        f"    config: {_joint_limits_config()}\n"
        f"    set: {{duration: {duration}, transient: 0.1}}\n"
        f"    grid: {{outer.alpha: [{', '.join(map(str, alphas))}]}}\n"
        "grid:\n"
        "  outer.method: [pseudoinverse, qp]\n"
    )
    return path


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "results.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


def _run(config: Path, out: Path, *options: str) -> int:
    return main(["run", str(config), "--out", str(out), "--no-report", *options])


@pytest.mark.slow
def test_dask_gives_the_local_results(tmp_path: Path) -> None:
    """A LocalCluster of two workers writes the same rows (timings aside) and the same traces."""
    pytest.importorskip("distributed")
    config = _comparison(tmp_path, 1.0, (0, -20))
    assert _run(config, tmp_path / "local") == 0
    assert _run(config, tmp_path / "dask", "--executor", "dask", "--jobs", "2") == 0
    local, dask = _rows(tmp_path / "local"), _rows(tmp_path / "dask")
    assert [r["run"] for r in dask] == [r["run"] for r in local]
    assert len(local) == 4
    for a, b in zip(local, dask, strict=True):
        assert {k: v for k, v in b.items() if k not in TIMINGS} == {k: v for k, v in a.items() if k not in TIMINGS}
        assert a["status"] == "ok"
        ta, tb = load_trace(tmp_path / "local" / a["trace"]), load_trace(tmp_path / "dask" / b["trace"])
        assert (tb.length, tb.status, tb.tracking_start, tb.meta) == (ta.length, ta.status, ta.tracking_start, ta.meta)
        for name in ta.data:
            if name != "solve_time":
                np.testing.assert_array_equal(tb[name], ta[name], err_msg=f"{a['run']}: {name}")


@pytest.mark.slow
def test_lost_worker_loses_and_duplicates_no_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A worker killed (SIGKILL) while running a run: its run is rescheduled; every run is kept once."""
    distributed = pytest.importorskip("distributed")
    duration, alphas = 2.0, (0, -10, -20)
    config = _comparison(tmp_path, duration, alphas)
    killed: list[str] = []

    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR
        ) as cluster,
        distributed.Client(cluster) as client,
    ):

        def kill_a_busy_worker() -> None:
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline:
                busy = {w: keys for w, keys in client.processing().items() if keys}
                if busy:
                    worker, keys = next(iter(busy.items()))
                    pid = client.run(os.getpid, workers=[worker])[worker]
                    os.kill(pid, signal.SIGKILL)
                    killed.extend(keys)
                    return
                time.sleep(0.01)

        killer = threading.Thread(target=kill_a_busy_worker, daemon=True)
        killer.start()
        code = _run(config, tmp_path / "out", "--executor", "dask", "--scheduler", cluster.scheduler_address)
        killer.join(timeout=5.0)

    assert code == 0
    assert killed, "no worker was killed"
    runs = [f"joint_limits/{m}/alpha={a}" for m in ("pseudoinverse", "qp") for a in alphas]
    assert f"{len(runs)} runs: {len(runs)} ran, 0 already complete; ok {len(runs)};" in capsys.readouterr().out
    rows = _rows(tmp_path / "out")
    assert [r["run"] for r in rows] == runs
    # the tasks (runs, or the batched engine's batches) are keyed by their runs' configs
    from redqp.config.comparison import load_plan
    from redqp.execution.batched import plan_tasks
    from redqp.execution.dask_executor import task_key

    tasks = plan_tasks(load_plan(config).runs, "batched")
    assert {task_key(t) for t in tasks} >= set(killed)
    for row in rows:
        trace = load_trace(tmp_path / "out" / row["trace"])
        assert (row["status"], trace.status, trace.length) == ("ok", "ok", round(duration / 1e-3))
        assert math.isclose(float(row["tracked_s"]), duration)
    assert sorted(p.name for p in (tmp_path / "out" / "traces").iterdir()) == sorted(
        r["trace"].removeprefix("traces/") for r in rows
    )


@pytest.mark.slow
def test_ctrl_c_keeps_finished_runs_and_closes_the_cluster(
    tmp_path: Path, redqp_process: Callable[..., RedqpProcess], results_rows: Callable[[Path], list[dict[str, str]]]
) -> None:
    """Ctrl-C (SIGINT to the process group) after the first row: exit 130, finished runs kept, resumable."""
    pytest.importorskip("distributed")
    duration, alphas = 2.0, (0, -5, -10, -15)
    config, out = _comparison(tmp_path, duration, alphas), tmp_path / "out"
    args = ["run", str(config), "--out", str(out), "--no-report"]
    args += ["--executor", "dask", "--jobs", "2", "--engine", "serial"]  # a task per run: one finishes first
    process = redqp_process(*args)
    process.wait_for(lambda: results_rows(out), "the first finished run")
    stopped = process.stop(signal.SIGINT, group=True)
    assert stopped.returncode == 130, stopped.stderr
    assert "Traceback" not in stopped.stderr
    kept = results_rows(out)
    assert 1 <= len(kept) < 2 * len(alphas)
    for row in kept:
        trace = load_trace(out / row["trace"])
        assert (row["status"], trace.length) == ("ok", round(duration / 1e-3))
    assert sorted(p.name for p in out.rglob("*") if p.is_file()) == sorted(
        ["metadata.json", "results.csv"] + [r["trace"].removeprefix("traces/") for r in kept]
    )
    resumed = subprocess.run(
        [sys.executable, "-m", "redqp", *args], capture_output=True, text=True, timeout=120.0, check=True
    )
    total = 2 * len(alphas)
    assert f"{total} runs: {total - len(kept)} ran, {len(kept)} already complete; ok {total};" in resumed.stdout


def test_dask_not_installed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--executor dask`` without Dask: one line, exit 2, nothing written."""
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed now fails
    config = _comparison(tmp_path, 1.0, (0,))
    assert _run(config, tmp_path / "out", "--executor", "dask") == 2
    assert capsys.readouterr().err == f"error: {MISSING_DASK}\n"
    assert MISSING_DASK == (
        "--executor dask needs Dask, which is not installed; install it with: pip install 'redqp[dask]'"
    )
    assert not (tmp_path / "out").exists()


def test_scheduler_without_dask_executor(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--scheduler`` belongs to ``--executor dask``; with the local executor it is refused."""
    config = _comparison(tmp_path, 1.0, (0,))
    assert _run(config, tmp_path / "out", "--scheduler", "tcp://127.0.0.1:8786") == 2
    assert capsys.readouterr().err == "error: --scheduler tcp://127.0.0.1:8786: only with --executor dask\n"
    assert not (tmp_path / "out").exists()


def test_unreachable_scheduler(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A scheduler address nobody listens on: one line naming it and what is allowed, exit 2."""
    pytest.importorskip("distributed")
    monkeypatch.setattr(dask_executor, "CONNECT_TIMEOUT_S", 0.5)
    config = _comparison(tmp_path, 1.0, (0,))
    assert _run(config, tmp_path / "out", "--executor", "dask", "--scheduler", "tcp://127.0.0.1:1") == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --scheduler tcp://127.0.0.1:1: cannot connect (")
    assert err.endswith("); allowed: the address of a running Dask scheduler, e.g. tcp://HOST:8786\n")
    assert err.count("\n") == 1
    assert _rows(tmp_path / "out") == []
