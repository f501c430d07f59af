"""What several test modules share: the OpenGL backend, a tiny comparison, a results table, the signal harness.

The OpenGL backend of the rendering tests is chosen before any test module imports MuJoCo.

The harness starts ``python -m redqp ARGS`` in a session of its own (its own process group, as a
shell job), waits for something to appear, signals the process alone or its whole group (Ctrl-C
in a terminal), and measures how long the command takes to exit. A process a test leaves running
is killed with its group when the test ends.
"""

from __future__ import annotations

import contextlib
import csv
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from redqp.render.backend import choose_backend

choose_backend()

#: The packaged paper run configs.
_CONFIGS = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments"


@pytest.fixture(scope="module")
def tiny_comparison() -> Callable[..., Path]:
    """``make(folder, *options, report="")``: run the tiny comparison into ``folder/out`` and return that folder.

    Two runs of the paper's joint-limit experiment (0.3 s each, transient 0.1 s), pseudoinverse and
    qp at α = 0, written as ``folder/tiny.yaml`` with ``report`` appended (e.g. a ``report:`` key),
    run by ``redqp run`` with ``options`` (e.g. ``--no-report``).
    """
    from redqp.cli import main

    def make(folder: Path, *options: str, report: str = "") -> Path:
        config = folder / "tiny.yaml"
        config.write_text(
            "name: tiny\n"
            "experiments:\n"
            "  joint_limits:\n"
            f"    config: {_CONFIGS / 'paper_joint_limits.yaml'}\n"
            "    set: {duration: 0.3, transient: 0.1}\n"
            "grid: {outer.method: [pseudoinverse, qp]}\n" + report
        )
        out = folder / "out"
        assert main(["run", str(config), "--out", str(out), *options]) == 0
        return out

    return make


def read_rows(out: Path) -> list[dict[str, str]]:
    """The rows of ``out/results.csv`` (none when it is not written yet)."""
    if not (out / "results.csv").is_file():
        return []
    with (out / "results.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture
def results_rows() -> Callable[[Path], list[dict[str, str]]]:
    """:func:`read_rows`: the rows of an output folder's ``results.csv``."""
    return read_rows


@dataclass
class Stopped:
    """How a signalled command ended: its exit code, the seconds from the signal to the exit, its stderr."""

    returncode: int
    seconds: float
    stderr: str


class RedqpProcess:
    """``python -m redqp *args`` in its own session (process group), with pipes for its output."""

    def __init__(self, args: tuple[str, ...]) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-m", "redqp", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        self.pid = self.process.pid

    def wait_for(self, condition: Callable[[], object], what: str, timeout: float = 120.0) -> None:
        """Poll ``condition`` every 10 ms until it holds; fail if the process exits first or ``timeout`` [s] passes."""
        deadline = time.monotonic() + timeout
        while not condition():
            if self.process.poll() is not None:
                raise AssertionError(
                    f"redqp exited ({self.process.returncode}) before {what}: {self.process.stderr.read()}"
                )  # type: ignore[union-attr]
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {what}")
            time.sleep(0.01)

    def stop(self, signum: signal.Signals, group: bool = False) -> Stopped:
        """Send ``signum`` to the process (``group``: to its whole process group) and wait for it to exit."""
        sent = time.monotonic()
        if group:
            os.killpg(self.pid, signum)
        else:
            self.process.send_signal(signum)
        while self.process.poll() is None and time.monotonic() - sent < 30.0:
            time.sleep(0.005)
        seconds = time.monotonic() - sent
        _, err = self.process.communicate(timeout=60)
        return Stopped(self.process.returncode, seconds, err)


@pytest.fixture
def redqp_process() -> Iterator[Callable[..., RedqpProcess]]:
    """Start ``python -m redqp ARGS`` (:class:`RedqpProcess`); whatever still runs at the end is killed."""
    started: list[RedqpProcess] = []

    def start(*args: str) -> RedqpProcess:
        started.append(RedqpProcess(args))
        return started[-1]

    yield start
    for running in started:
        if running.process.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(running.pid, signal.SIGKILL)
            running.process.communicate(timeout=60)
