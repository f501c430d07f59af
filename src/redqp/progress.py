"""The terminal progress of ``redqp run``: a counter of finished runs and the current run's simulated time."""

from __future__ import annotations

import sys
from typing import Any


class RunProgress:
    """The run counter and, below it, the progress of the current run (simulated s, ×real time, ETA).

    Both bars write to stderr and stay silent when it is not a terminal (``disable=None``).
    """

    def __init__(self) -> None:
        self.runs: Any = None
        self.steps: Any = None
        self._run: str | None = None

    def start(self, todo: int) -> None:
        from tqdm import tqdm

        self.runs = tqdm(total=todo, desc="redqp run", unit="run", disable=None, file=sys.stderr, position=0)

    def finished(self, count: int) -> None:
        self.runs.update(count - self.runs.n)

    def step(self, run: Any, step: int, steps: int) -> None:
        from tqdm import tqdm

        if self._run != run.name:
            if self.steps is not None:
                self.steps.close()
            period = run.config.control_period
            self._run = run.name
            self.steps = tqdm(
                total=round(steps * period, 3),
                desc=run.name,
                unit="s",
                disable=None,
                file=sys.stderr,
                position=1,
                leave=False,
                # simulated seconds per wall-clock second: the real-time factor
                bar_format="{desc}: {n:.1f}/{total:.1f} s simulated, {rate_fmt} (× real time), ETA {remaining}",
            )
        self.steps.update(round(step * run.config.control_period, 3) - self.steps.n)

    def close(self) -> None:
        """Close both bars and stop tqdm's monitor thread, which outlives its bars.

        The process then runs one thread again: the report draws its figures in forked workers
        only then (:func:`redqp.report.canvas.can_fork`).
        """
        from tqdm import tqdm

        for bar in (self.steps, self.runs):
            if bar is not None:
                bar.close()
        if tqdm.monitor is not None:
            tqdm.monitor.exit()
            tqdm.monitor = None
