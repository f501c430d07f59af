"""A run's exact statistics over every tracking step, for one run or a batch of runs (a run is a batch of one).

A trace keeps every ``every``-th control step; the statistics the metrics read
(:attr:`~redqp.simulation.trace.Trace.summary`) cover *every* tracking step, so that they do not
depend on the decimation. Both engines hand the tally the rows of the tracking steps, in order, a
block at a time: the per-run engine one run's, the batched engine ``B`` runs' side by side, and
the metrics the recorded rows of a trace whose summary is absent or for another transient.

Steps at tracking time ``t − t_track ≥ transient`` are *steady*; the error statistics (sums of
squares, maxima) cover those only, everything else (initial and final values, maxima of the limit
violation and of ``‖J‖₂``, saturation and fallback counts) covers the whole tracking phase. The
orientation error [rad] of a pose task is counted like the position error [m]; without
orientation its statistics stay NaN.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int_]

#: Tolerance on the sample times [s] when splitting a run at the transient.
TIME_TOLERANCE = 1e-9

#: Tracking steps a :class:`Tally` buffers before counting them, when the trace does not record every step.
BLOCK = 1000

#: The per-step fields the tally reads (names of :data:`redqp.simulation.trace.FIELDS`).
TALLIED = ("t", "qd", "error_norm", "cost", "v_d", "limit_violation", "saturated", "failed", "jacobian_norm",
           "orientation_error")  # fmt: skip

#: The statistics of :meth:`Tally.as_dict`, by name (``tracking_start`` and ``transient`` [s] are its settings).
STATISTICS = (
    "cost_final", "cost_initial", "error_final", "error_initial", "error_max", "error_sum_sq", "failed",
    "jacobian_norm_max", "limit_violation_max", "orientation_final", "orientation_initial", "orientation_max",
    "orientation_sum_sq", "saturated", "steady_steps", "tracking_start", "tracking_steps", "transient",
    "velocity_error_sq_final", "velocity_error_sq_initial",
)  # fmt: skip


class Tally:
    """The statistics of ``B`` runs in arrays (B,), counted a block of tracking steps at a time.

    Args:
        nsim: Runs ``B``.
        tracking_start: Time [s] at which tracking starts (shared).
        transient: Tracking time [s] excluded from the error statistics, per run (B,) or one for all.
        orientation: Whether the task has an orientation error to count.
    """

    def __init__(self, nsim: int, tracking_start: float, transient: ArrayLike, orientation: bool) -> None:
        self.orientation = orientation
        transient = np.broadcast_to(np.asarray(transient, dtype=float), (nsim,))
        self.steady_from = tracking_start + transient - TIME_TOLERANCE
        self.values = {name: np.zeros(nsim) for name in STATISTICS}
        v = self.values
        v["tracking_start"][:] = tracking_start
        v["transient"][:] = transient
        nan_fields = ["error_initial", "error_final", "cost_initial", "cost_final", "velocity_error_sq_initial",
                      "velocity_error_sq_final", "orientation_initial", "orientation_final"]  # fmt: skip
        if not orientation:
            nan_fields += ["orientation_sum_sq", "orientation_max"]
        for name in nan_fields:
            v[name][:] = np.nan
        # the buffer of :meth:`put` (empty until :meth:`buffer`)
        self._block: dict[str, FloatArray] = {}
        self._recorded = np.zeros((0, nsim), dtype=bool)
        self._fields: list[FloatArray] = []
        self._filled = 0

    def buffer(self, n: int, steps: int) -> None:
        """Prepare to buffer up to ``steps`` tracking steps (at most :data:`BLOCK`) of ``n`` joints for :meth:`put`."""
        size = max(1, min(steps, BLOCK))
        nsim = len(self.steady_from)
        shapes = {"qd": (n,), "v_d": (n,)}
        self._block = {name: np.zeros((size, nsim, *shapes.get(name, ()))) for name in TALLIED}
        self._recorded = np.zeros((size, nsim), dtype=bool)
        self._fields = [self._block[name] for name in TALLIED]
        self._filled = 0

    def put(self, recorded: BoolArray | bool, values: tuple[ArrayLike, ...]) -> None:
        """Buffer one tracking step: the values of :data:`TALLIED` in order, of the runs where ``recorded``.

        The values are (B, …) arrays, or one run's scalars and (n,) arrays; a full buffer is
        counted (:meth:`count_rows`). A run's recorded steps must be a prefix of each block (a
        run that stops records no more).
        """
        j = self._filled
        self._recorded[j] = recorded
        for field, value in zip(self._fields, values, strict=True):
            field[j] = value
        self._filled = j + 1
        if self._filled == len(self._recorded):
            self.flush()

    def flush(self) -> None:
        """Count the buffered steps (:meth:`put`) and empty the buffer."""
        filled = self._filled
        if filled:
            self.count_rows(
                {name: rows[:filled] for name, rows in self._block.items()}, self._recorded[:filled].sum(axis=0)
            )
            self._filled = 0

    def count_rows(self, rows: Mapping[str, FloatArray], counts: ArrayLike) -> None:
        """Count the tracking steps of ``rows``: the fields of :data:`TALLIED`, (K, B, …) each, in step order.

        Run ``i`` counts its first ``counts[i]`` rows (the others are stand-ins of a run that
        stopped); every run's rows share their times (``t`` (K, B), its first column read).
        ``‖v_d − q̇‖²`` [rad²/s²] is formed here from the rows' ``v_d`` and ``qd``.
        """
        if not len(rows["t"]):
            return
        dv = rows["v_d"] - rows["qd"]
        self.add_steps(
            np.asarray(counts, dtype=int), np.asarray(rows["t"][:, 0], dtype=float), rows["error_norm"], rows["cost"],
            rows["limit_violation"], np.asarray(rows["saturated"], dtype=bool), np.asarray(rows["failed"], dtype=bool),
            rows["jacobian_norm"], np.einsum("kbj,kbj->kb", dv, dv), rows["orientation_error"],
        )  # fmt: skip

    def add_steps(
        self, counts: IntArray, t: FloatArray, error: FloatArray, cost: FloatArray, violation: FloatArray,
        saturated: BoolArray, failed: BoolArray, jnorm: FloatArray, dv_sq: FloatArray, orientation: FloatArray,
    ) -> None:  # fmt: skip
        """Count ``K`` tracking steps at times ``t`` (K,) [s], in order: the first ``counts[i]`` of run ``i``.

        The arrays are (K, B), one row per step: the position error ``‖x̃_p‖`` [m], ``H(q)``, the
        joint-range violation [rad], saturation, fallback, ``‖J‖₂``, ``‖v_d − q̇‖²`` [rad²/s²] and
        the orientation error [rad] (read only with ``orientation``). The sums of squares are
        accumulated in step order, so blocks of any size give the same statistics bit for bit.
        """
        v, nsim = self.values, len(counts)
        valid = np.arange(len(t))[:, None] < counts
        counted = counts > 0
        first = counted & (v["tracking_steps"] == 0)
        last = (np.maximum(counts - 1, 0), np.arange(nsim))
        initial = {"cost_initial": cost, "error_initial": error, "velocity_error_sq_initial": dv_sq}
        final = {"cost_final": cost, "error_final": error, "velocity_error_sq_final": dv_sq}
        if self.orientation:
            initial["orientation_initial"] = orientation
            final["orientation_final"] = orientation
        if first.any():
            for name, value in initial.items():
                v[name] = np.where(first, value[0], v[name])
        for name, value in final.items():
            v[name] = np.where(counted, value[last], v[name])
        v["tracking_steps"] += counts
        steady = valid & (t[:, None] >= self.steady_from)
        v["steady_steps"] += steady.sum(axis=0)
        errors = [("error", error)] + ([("orientation", orientation)] if self.orientation else [])
        for name, value in errors:
            v[f"{name}_sum_sq"] = _sequential_sum(v[f"{name}_sum_sq"], np.where(steady, value * value, 0.0))
            v[f"{name}_max"] = _largest(v[f"{name}_max"], steady, value)
        v["limit_violation_max"] = _largest(v["limit_violation_max"], valid, violation)
        v["jacobian_norm_max"] = _largest(v["jacobian_norm_max"], valid, jnorm)
        v["saturated"] += (valid & saturated).sum(axis=0)
        v["failed"] += (valid & failed).sum(axis=0)

    def as_dict(self, sim: int = 0) -> dict[str, float]:
        """Run ``sim``'s statistics by name (counts as floats, for the trace's JSON header)."""
        return {name: float(values[sim]) for name, values in self.values.items()}


def _sequential_sum(start: FloatArray, terms: FloatArray) -> FloatArray:
    """``start + terms[0] + terms[1] + …`` (B,) added in that order, as a running sum does (``terms`` (K, B))."""
    return np.add.accumulate(np.concatenate([start[None], terms]), axis=0)[-1]


def _largest(start: FloatArray, rows: BoolArray, values: FloatArray) -> FloatArray:
    """``fmax`` of ``start`` (B,) and the ``values`` (K, B) where ``rows``: NaN-ignoring, as ``np.fmax`` per step."""
    return np.fmax(start, np.fmax.reduce(np.where(rows, values, np.nan), axis=0))
