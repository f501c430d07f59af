"""Wall-clock measurement of small functions: interleaved blocks, warm-up, median and p99.

Every timed call is bracketed by :func:`time.perf_counter_ns` (about 50 ns, not subtracted); the
garbage collector is paused while sampling. Functions compared are measured *interleaved*: in
alternating blocks of consecutive calls, so that a change in machine load affects them alike and
their ratio stays meaningful on a busy machine, while each call runs as warm as in a loop.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

#: The clock's own cost [ns] is below this on the machines measured; samples are not corrected.
_NS_PER_US = 1e3


@dataclass(frozen=True)
class Stats:
    """Summary of the samples of one measured function [µs].

    Attributes:
        median: Median [µs].
        p99: 99th percentile [µs].
        mean: Mean [µs].
        samples: Number of samples.
    """

    median: float
    p99: float
    mean: float
    samples: int

    @classmethod
    def of(cls, ns: np.ndarray) -> Stats:
        """Statistics of samples given in nanoseconds."""
        us = np.asarray(ns, dtype=float) / _NS_PER_US
        return cls(float(np.median(us)), float(np.percentile(us, 99)), float(us.mean()), int(us.size))

    def as_dict(self) -> dict[str, float | int]:
        """``{"median_us", "p99_us", "mean_us", "samples"}``."""
        return {"median_us": self.median, "p99_us": self.p99, "mean_us": self.mean, "samples": self.samples}


#: A measured function: ``(prepare, call)``, ``prepare`` (or ``None``) run untimed before each call.
Timed = tuple[Callable[[], object] | None, Callable[[], object]]


def interleaved(funcs: Mapping[str, Timed], rounds: int, block: int = 25, warmup: int = 1) -> dict[str, Stats]:
    """Time functions side by side: ``rounds`` rounds, each running every function ``block`` times.

    Each function runs in blocks of consecutive calls, so its caches are as warm as in a loop
    of that function alone (as in a control loop), and the blocks of all functions alternate, so
    a change of machine load during the measurement is spread over all of them and their ratios
    stay meaningful. ``warmup`` untimed rounds come first.

    Returns:
        Name → :class:`Stats` over ``rounds × block`` samples.
    """
    items = list(funcs.items())
    out = {name: np.empty(rounds * block, dtype=np.int64) for name, _ in items}
    clock = time.perf_counter_ns
    enabled = gc.isenabled()
    gc.disable()
    try:
        for r in range(-warmup, rounds):
            for name, (prepare, call) in items:
                samples = out[name]
                for j in range(block):
                    if prepare is not None:
                        prepare()
                    t0 = clock()
                    call()
                    t1 = clock()
                    if r >= 0:
                        samples[r * block + j] = t1 - t0
    finally:
        if enabled:
            gc.enable()
    return {name: Stats.of(ns) for name, ns in out.items()}


def staged(stages: int, body: Callable[[list[int]], object], samples: int, warmup: int = 50) -> list[Stats]:
    """Time the stages of one loop body: ``body(stamps)`` appends ``stages + 1`` clock readings.

    The body calls :func:`time.perf_counter_ns` itself between its stages, so the breakdown of
    one call is measured inside that call (the stage times add up to the whole).

    Returns:
        One :class:`Stats` per stage, in order.
    """
    out = np.empty((samples, stages), dtype=np.int64)
    stamps: list[int] = []
    enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(warmup):
            stamps.clear()
            body(stamps)
        for i in range(samples):
            stamps.clear()
            body(stamps)
            out[i] = np.diff(stamps)
    finally:
        if enabled:
            gc.enable()
    return [Stats.of(out[:, k]) for k in range(stages)]


class StageClock:
    """A stage hook (``QPResolver.on_stage`` and the like): a clock reading as each stage ends.

    :meth:`start` points it at the list of one :func:`staged` sample and takes the first reading.
    """

    def __init__(self) -> None:
        self.stamps: list[int] = []

    def start(self, stamps: list[int]) -> None:
        """Record into ``stamps`` (cleared), starting with the current reading."""
        stamps.clear()
        stamps.append(time.perf_counter_ns())
        self.stamps = stamps

    def __call__(self, stage: str) -> None:
        self.stamps.append(time.perf_counter_ns())


def wall_time(func: Callable[[], object]) -> float:
    """Seconds taken by one call of ``func`` (garbage collection left on: a realistic run)."""
    t0 = time.perf_counter()
    func()
    return time.perf_counter() - t0
