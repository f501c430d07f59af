"""Figures drawn in worker processes: the same bytes, the same first error, a prompt stop on a signal.

``render_report(jobs=N)`` (``redqp report --jobs N``, ``redqp run --jobs N``) draws the figure
specs in forked workers; only the parent writes. The report written with two workers is compared
byte for byte with the one drawn in this process; an error raised by a figure is the one the
serial pass raises; a worker that dies is an error, not a hang; SIGINT or SIGTERM during the
drawing stops ``redqp report`` within a second, leaving the figures already written whole and no
worker behind.
"""

from __future__ import annotations

import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib as mpl
import pytest
from matplotlib.figure import Figure

from redqp.cli import main
from redqp.errors import ResultsError
from redqp.progress import RunProgress
from redqp.report import canvas
from redqp.report.render import render_report

if TYPE_CHECKING:
    from conftest import RedqpProcess

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "src" / "redqp" / "experiments"
PAPER = ROOT / "comparisons" / "paper"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory, tiny_comparison: Callable[..., Path]) -> Path:
    """A two-run comparison (0.3 s each, pseudoinverse and qp): six figures, traces present, no report yet."""
    return tiny_comparison(tmp_path_factory.mktemp("parallel"), "--no-report")


@pytest.fixture
def forking(monkeypatch: pytest.MonkeyPatch) -> None:
    """Draw in forked workers even in this process, where earlier tests may leave threads running.

    (The Dask tests leave Dask's and tqdm's idle threads behind; ``redqp`` itself then draws in
    this process, see ``test_a_process_running_threads_draws_its_figures_itself``. These workers
    only draw, touching nothing those threads hold.)
    """
    monkeypatch.setattr(canvas, "can_fork", lambda: True)


def _files(root: Path) -> dict[str, bytes]:
    paths = [root / "report.md", root / "report.html", *sorted((root / "figures").glob("*.png"))]
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in paths}


@pytest.mark.usefixtures("forking")
def test_two_workers_write_the_bytes_of_the_serial_pass(
    tiny: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """report.md, report.html and every PNG are byte-identical with 1 and 2 jobs; with 2, workers drew them."""
    serial, parallel, pids = tmp_path / "serial", tmp_path / "parallel", tmp_path / "pids"
    shutil.copytree(tiny, serial)
    shutil.copytree(tiny, parallel)
    pids.mkdir()
    render_report(serial, jobs=1)
    real = canvas.png_bytes

    def recorded(fig: Figure) -> bytes:
        (pids / str(os.getpid())).touch()  # a forked worker inherits this patch
        return real(fig)

    monkeypatch.setattr(canvas, "png_bytes", recorded)
    render_report(parallel, jobs=2)
    expected = _files(serial)
    assert len([name for name in expected if name.endswith(".png")]) == 6
    assert _files(parallel) == expected
    drew = {int(p.name) for p in pids.iterdir()}
    assert os.getpid() not in drew
    assert 1 <= len(drew) <= 2
    assert multiprocessing.active_children() == []


def _line() -> Figure:
    fig = canvas.new_figure(2.0, 1.5)
    fig.add_subplot().plot([0.0, 1.0, 0.5])
    return fig


def _failing(message: str) -> Callable[[], Figure | None]:
    def draw() -> Figure | None:
        raise ResultsError(message)

    return draw


def _styled() -> Figure | None:
    """Draws nothing under the report's style; raises anywhere else."""
    if mpl.rcParams["font.size"] != 9 or mpl.rcParams["font.family"] != ["DejaVu Sans"]:
        raise AssertionError(f"drawn without the report's style: font {mpl.rcParams['font.size']}")
    return None


@pytest.mark.usefixtures("forking")
def test_workers_draw_under_the_report_style() -> None:
    """canvas.style() applies in every worker (the parent is not under it)."""
    assert mpl.rcParams["font.size"] != 9
    assert list(canvas.draw_pngs([_styled] * 4, jobs=2)) == [None] * 4


@pytest.mark.usefixtures("forking")
@pytest.mark.parametrize("jobs", [1, 2])
def test_the_first_failing_figure_is_the_error(jobs: int) -> None:
    """The error of the first failing spec in order (not the first to fail in time), after the figures before it."""
    draws = [_line, _failing("plot data of run a: no field q"), _line, _failing("plot data of run b: no field q")]
    drawn: list[bytes | None] = []

    def draw_all() -> None:
        for png in canvas.draw_pngs(draws, jobs=jobs):
            drawn.append(png)

    with pytest.raises(ResultsError) as caught:
        draw_all()
    assert str(caught.value) == "plot data of run a: no field q"
    assert drawn == [canvas.draw_png(_line)]
    assert multiprocessing.active_children() == []


def _die() -> Figure | None:
    os._exit(3)


@pytest.mark.usefixtures("forking")
def test_a_worker_that_dies_is_an_error_not_a_hang() -> None:
    """A worker killed while drawing (out of memory, SIGKILL) ends the pass with BrokenProcessPool."""
    started = time.monotonic()
    with pytest.raises(BrokenProcessPool):
        list(canvas.draw_pngs([_line, _die, _line], jobs=2))
    assert time.monotonic() - started < 30.0
    assert multiprocessing.active_children() == []


def test_a_process_running_threads_draws_its_figures_itself(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """With another thread alive (forking could deadlock the child) jobs=2 draws here, the same bytes."""
    expected = canvas.draw_png(_line)
    real, pids = canvas.png_bytes, []

    def recorded(fig: Figure) -> bytes:
        pids.append(os.getpid())
        return real(fig)

    monkeypatch.setattr(canvas, "png_bytes", recorded)
    stop = threading.Event()
    waiter = threading.Thread(target=stop.wait)
    waiter.start()
    try:
        assert not canvas.can_fork()
        pngs = list(canvas.draw_pngs([_line, _line], jobs=2))
    finally:
        stop.set()
        waiter.join()
    assert pids == [os.getpid()] * 2
    assert pngs == [expected] * 2


def test_the_run_progress_leaves_no_thread() -> None:
    """`redqp run` closes its progress bars and tqdm's monitor thread before the report forks its workers."""
    before = set(threading.enumerate())
    bars = RunProgress()
    bars.start(2)
    assert any(t.name == "tqdm_monitor" for t in threading.enumerate())
    bars.finished(1)
    bars.close()
    assert set(threading.enumerate()) <= before - {t for t in before if t.name == "tqdm_monitor"}


@pytest.mark.parametrize("command", ["run", "report"])
def test_negative_jobs_is_refused(command: str, tiny: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`--jobs -1` exits 2 with the same message for `redqp run` and `redqp report`."""
    target = str(tiny) if command == "report" else str(CONFIGS / "paper_joint_limits.yaml")
    assert main([command, target, "--jobs", "-1"]) == 2
    assert capsys.readouterr().err == "error: --jobs -1: must be >= 0 (0: one per CPU)\n"


def test_jobs_given_to_the_report(tiny: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`redqp report` draws with one worker per CPU unless --jobs says otherwise; `redqp run` passes its --jobs.

    Both render the report's videos unless --no-video.
    """
    import redqp.report.render as render

    asked: list[tuple[int, bool]] = []

    def spy(root: Path, settings: object = None, jobs: int = 1, videos: bool = True, warn: object = None) -> list[Path]:
        asked.append((jobs, videos))
        return [root / "report.md", root / "report.html"]

    monkeypatch.setattr(render, "render_report", spy)
    assert main(["report", str(tiny)]) == 0
    assert main(["report", str(tiny), "--jobs", "3", "--no-video"]) == 0
    config = tiny.parent / "tiny.yaml"
    assert main(["run", str(config), "--out", str(tiny), "--jobs", "2"]) == 0  # both runs complete: the report only
    assert main(["run", str(config), "--out", str(tiny), "--jobs", "2", "--no-video"]) == 0
    assert asked == [(os.cpu_count() or 1, True), (3, False), (2, True), (2, False)]


def _paper_inputs(out: Path, videos: bool = False) -> Path:
    """The committed inputs of the paper comparison's report, copied into ``out``: no traces, no outputs.

    With ``videos``, the committed videos and their posters too: they are rendered from traces, so
    a report without traces keeps (and links) the ones it finds and cannot remake them.
    """
    out.mkdir()
    for name in ("results.csv", "metadata.json"):
        shutil.copy(PAPER / name, out / name)
    shutil.copytree(PAPER / "plotdata", out / "plotdata")
    if not videos:
        return out
    (out / "figures").mkdir()
    for video in sorted((PAPER / "figures").glob("*_video.mp4")):
        shutil.copy(video, out / "figures" / video.name)
        shutil.copy(video.with_suffix(".png"), out / "figures" / video.with_suffix(".png").name)
    return out


@pytest.mark.slow
def test_the_committed_paper_report_with_two_workers(tmp_path: Path) -> None:
    """`redqp report --jobs 2` on the committed inputs writes the committed report and its 24 figures byte for byte."""
    out = _paper_inputs(tmp_path / "paper", videos=True)
    done = subprocess.run(
        [sys.executable, "-m", "redqp", "report", str(out), "--jobs", "2"],
        capture_output=True, text=True, check=False, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout == f"wrote {out / 'report.md'}, {out / 'report.html'} and 24 figures\n"
    assert _files(out) == _files(PAPER)


#: Longest time [s] from the signal to the exit of the interrupted `redqp report`.
PROMPT_EXIT_S = 1.0


@pytest.mark.slow
@pytest.mark.parametrize(
    ("signum", "group"), [(signal.SIGINT, True), (signal.SIGTERM, False)], ids=["ctrl-c", "kill-pid"]
)
def test_a_signal_stops_the_drawing(
    tmp_path: Path, signum: signal.Signals, group: bool, redqp_process: Callable[..., RedqpProcess]
) -> None:
    """`redqp report --jobs 2` on the paper comparison, signalled mid-way: prompt exit 128 + signum, nothing left.

    The figures written before the signal are whole (the committed bytes), no temporary file or
    lock stays, and no worker outlives the command (its process group is empty).
    """
    out = _paper_inputs(tmp_path / "paper")
    process = redqp_process("report", str(out), "--jobs", "2")
    process.wait_for(lambda: list(out.glob("figures/*.png")), "the first figure", timeout=60.0)
    stopped = process.stop(signum, group)

    assert stopped.seconds < PROMPT_EXIT_S
    assert stopped.returncode == 128 + signum, stopped.stderr
    assert stopped.stderr == f"\ninterrupted by {signum.name}\n"
    written = sorted((out / "figures").glob("*.png"))
    assert 1 <= len(written) < len(list((PAPER / "figures").glob("*.png"))), "the signal must arrive mid-way"
    for path in written:
        assert path.read_bytes() == (PAPER / "figures" / path.name).read_bytes()
    assert not list(out.rglob("*.tmp"))
    assert not (out / ".redqp.lock").exists()
    assert not (out / "report.md").exists()
    with pytest.raises(ProcessLookupError):
        os.killpg(process.pid, 0)  # no worker left in the command's process group
