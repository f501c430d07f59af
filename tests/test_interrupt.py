"""Interrupting a real `redqp run` process loses nothing finished, and the rerun resumes.

Each test starts ``python -m redqp run`` on a comparison of eight 3-second runs, in this process
(``--jobs 1``) or with two worker processes, waits until at least one run is recorded in
``results.csv``, and sends a signal: to the ``redqp`` process alone (``kill PID``) or to its whole
process group (Ctrl-C in a terminal, or a SIGTERM to the group). It checks that the process exits
within a second with 128 + signal, that every row of ``results.csv`` is a complete run whose trace
loads in full (the interrupted run has no row, in particular no error row), that no temporary
file or lock is left, and that rerunning the same command computes exactly the runs that were
missing and leaves the finished traces untouched. A second `redqp run` into a folder another one
is writing is refused.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from redqp.cli import main
from redqp.results.traces import load_trace

if TYPE_CHECKING:
    from conftest import RedqpProcess

CONFIGS = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments"

ALPHAS = (0, -3, -6, -9, -12, -15, -18, -21)
DURATION = 3.0
STEPS = round(DURATION / 1e-3)

pytestmark = pytest.mark.slow


def _comparison(tmp_path: Path) -> Path:
    path = tmp_path / "interrupt.yaml"
    path.write_text(
        "name: interrupt\n"
        "experiments:\n"
        "  joint_limits:\n"
        f"    config: {CONFIGS / 'paper_joint_limits.yaml'}\n"
        f"    set: {{duration: {DURATION}, transient: 0.1}}\n"
        f"    grid: {{outer.alpha: [{', '.join(map(str, ALPHAS))}]}}\n"
    )
    return path


#: Longest time [s] from the signal to the exit of the interrupted process.
PROMPT_EXIT_S = 1.0


def _run_args(config: Path, out: Path, jobs: int = 2, engine: str = "serial") -> tuple[str, ...]:
    """`redqp run CONFIG --out OUT --jobs JOBS --engine ENGINE --no-report`."""
    return ("run", str(config), "--out", str(out), "--jobs", str(jobs), "--no-report", "--engine", engine)


@pytest.mark.parametrize("jobs", [1, 2], ids=["jobs1", "jobs2"])
@pytest.mark.parametrize(
    ("signum", "group"),
    [(signal.SIGINT, True), (signal.SIGTERM, False), (signal.SIGTERM, True)],
    ids=["ctrl-c", "kill-pid", "kill-group"],
)
def test_interrupt_keeps_finished_runs_and_rerun_resumes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], signum: signal.Signals, group: bool, jobs: int,
    redqp_process: Callable[..., RedqpProcess], results_rows: Callable[[Path], list[dict[str, str]]],
) -> None:  # fmt: skip
    """Signal during the runs: prompt exit 128 + signum, complete rows only, no temporaries; the rerun runs the rest."""
    config, out = _comparison(tmp_path), tmp_path / "out"
    process = redqp_process(*_run_args(config, out, jobs))
    process.wait_for(lambda: len(results_rows(out)) >= 1, "the first recorded run")
    stopped = process.stop(signum, group)

    assert stopped.seconds < PROMPT_EXIT_S
    assert stopped.returncode == 128 + signum
    assert stopped.stderr.rstrip().endswith(
        f"interrupted by {signum.name}: finished runs are kept in {out / 'results.csv'}; "
        "run the same command again to resume"
    )
    rows = results_rows(out)
    assert 1 <= len(rows) < len(ALPHAS), "the signal must arrive while runs are still pending"
    for row in rows:  # every recorded run is complete: ok, full length, trace readable
        assert row["status"] == "ok"
        assert float(row["tracked_s"]) == pytest.approx(DURATION)
        trace = load_trace(out / row["trace"])
        assert (trace.status, trace.length) == ("ok", STEPS)
    assert not list(out.rglob("*.tmp"))
    assert not (out / ".redqp.lock").exists()
    kept = {row["trace"]: (out / row["trace"]).stat().st_mtime_ns for row in rows}

    capsys.readouterr()
    assert main(["run", str(config), "--out", str(out), "--jobs", "2", "--no-report"]) == 0
    missing = len(ALPHAS) - len(rows)
    summary = f"{len(ALPHAS)} runs: {missing} ran, {len(rows)} already complete; ok {len(ALPHAS)}; results in"
    assert summary in capsys.readouterr().out
    final = results_rows(out)
    assert [r["run"] for r in final] == [f"joint_limits/alpha={a}" for a in ALPHAS]
    assert all(r["status"] == "ok" for r in final)
    assert {t: (out / t).stat().st_mtime_ns for t in kept} == kept  # the finished runs were not recomputed


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "kill-pid"])
def test_interrupting_a_batch_keeps_nothing_of_it_and_rerun_completes(
    tmp_path: Path, signum: signal.Signals, redqp_process: Callable[..., RedqpProcess],
    results_rows: Callable[[Path], list[dict[str, str]]],
) -> None:  # fmt: skip
    """Signal while one batch (every run) steps: prompt exit 128 + signum, no row, no temporaries."""
    config, out = _comparison(tmp_path), tmp_path / "out"
    process = redqp_process(*_run_args(config, out, jobs=1, engine="batched"))
    process.wait_for(lambda: (out / "results.csv").is_file(), "the results file")
    time.sleep(0.5)  # the batch is stepping
    stopped = process.stop(signum)
    assert stopped.seconds < PROMPT_EXIT_S
    assert stopped.returncode == 128 + signum, stopped.stderr
    assert results_rows(out) == []
    assert not list(out.rglob("*.tmp"))
    assert not (out / ".redqp.lock").exists()
    resumed = subprocess.run(
        [sys.executable, "-m", "redqp", "run", str(config), "--out", str(out), "--no-report"],
        capture_output=True, text=True, check=True, timeout=120,
    )  # fmt: skip
    assert f"{len(ALPHAS)} runs: {len(ALPHAS)} ran, 0 already complete; ok {len(ALPHAS)}" in resumed.stdout
    assert [r["engine"] for r in results_rows(out)] == ["batched"] * len(ALPHAS)


def test_second_writer_is_refused_while_the_first_runs(
    tmp_path: Path, redqp_process: Callable[..., RedqpProcess], results_rows: Callable[[Path], list[dict[str, str]]]
) -> None:
    """Two `redqp run` into one folder: the second exits 2 naming the first one's pid; the first is unharmed."""
    config, out = _comparison(tmp_path), tmp_path / "out"
    first = redqp_process(*_run_args(config, out))
    first.wait_for(lambda: (out / ".redqp.lock").is_file() and (out / "results.csv").is_file(), "the lock")
    second = subprocess.run(
        [sys.executable, "-m", "redqp", "run", str(config), "--out", str(out), "--jobs", "2"],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert second.returncode == 2
    assert second.stderr == (
        f"error: {out}: another redqp process (pid {first.pid}) is writing into this folder; "
        f"wait for it to finish or choose another --out (lock file {out / '.redqp.lock'})\n"
    )
    assert first.stop(signal.SIGINT).returncode in (0, 130)
    assert all(row["status"] == "ok" for row in results_rows(out))
    assert not (out / ".redqp.lock").exists()
