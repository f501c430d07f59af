"""Stopping on SIGINT and SIGTERM: one exception that unwinds everything, and its handler.

:class:`Interrupted` derives from :class:`BaseException`, not :class:`Exception`: the handlers
that turn a failed run into a result row (``except Exception``) must not swallow a Ctrl-C, so it
unwinds the whole command, the ``finally`` blocks remove temporary files, and the command line
exits with 128 + the signal number.

Worker processes (the runs' pool, the report's figure pool) ignore both signals
(:func:`ignore_stop_signals`): the parent alone receives them, keeps what is finished, and ends
the workers itself (:func:`kill_workers`).
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from types import FrameType
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing.process import BaseProcess

#: The signals that stop a redqp command.
STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)


class Interrupted(BaseException):  # a signal, not an error: no "Error" suffix
    """SIGINT or SIGTERM arrived."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        """128 + signal number: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + self.signum


def _raise(signum: int, frame: FrameType | None) -> None:
    raise Interrupted(signum)


@contextlib.contextmanager
def signals_raise() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise :class:`Interrupted` (main thread only)."""
    previous = {s: signal.signal(s, _raise) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def ignore_stop_signals() -> None:
    """Worker initializer: the parent handles SIGINT and SIGTERM and stops the workers itself.

    Ctrl-C, or a SIGTERM sent to the whole process group, then reaches the parent alone, which
    keeps every finished result before it kills the workers; a worker killed on its own would
    turn its task into an error instead.
    """
    for s in STOP_SIGNALS:
        signal.signal(s, signal.SIG_IGN)


def kill_workers(pool: ProcessPoolExecutor) -> list[BaseProcess]:
    """Kill (SIGKILL) the worker processes of ``pool``, which ignore SIGINT and SIGTERM; return them.

    The caller joins them, then shuts the pool down (``cancel_futures=True``) to release its
    queues and threads.
    """
    processes: list[BaseProcess] = list((getattr(pool, "_processes", None) or {}).values())
    for process in processes:
        process.kill()
    return processes
