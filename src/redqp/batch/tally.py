"""The exact per-run statistics of :class:`~redqp.simulation.trace.StepTally`, for a batch at once."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from redqp.simulation.trace import TIME_TOLERANCE, StepTally

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int_]


class BatchTally:
    """``B`` :class:`StepTally` in arrays: the same statistics, one vectorised update per step or per block of steps.

    Args:
        nsim: Simulations ``B``.
        tracking_start: Time [s] at which tracking starts (shared).
        transient: Tracking time [s] excluded from the error statistics, per simulation (B,).
        orientation: Whether the task has an orientation error to count.
    """

    def __init__(self, nsim: int, tracking_start: float, transient: FloatArray, orientation: bool) -> None:
        self.orientation = orientation
        self.steady_from = tracking_start + np.asarray(transient, dtype=float) - TIME_TOLERANCE
        self.values = {
            name: np.zeros(nsim) for name in StepTally.__slots__ if name not in ("steady_from", "orientation")
        }
        v = self.values
        v["tracking_start"][:] = tracking_start
        v["transient"][:] = transient
        nan_fields = ["error_initial", "error_final", "cost_initial", "cost_final", "velocity_error_sq_initial",
                      "velocity_error_sq_final", "orientation_initial", "orientation_final"]  # fmt: skip
        if not orientation:
            nan_fields += ["orientation_sum_sq", "orientation_max"]
        for name in nan_fields:
            v[name][:] = np.nan

    def add(
        self, rows: BoolArray, t: float, error: FloatArray, cost: FloatArray, violation: FloatArray,
        saturated: BoolArray, failed: BoolArray, jnorm: FloatArray, dv_sq: FloatArray, orientation: FloatArray,
    ) -> None:  # fmt: skip
        """Count one tracking step at time ``t`` [s] for the simulations where ``rows`` (the arrays are (B,))."""
        self.add_steps(
            np.asarray(rows, dtype=int), np.array([t]), error[None], cost[None], violation[None], saturated[None],
            failed[None], jnorm[None], dv_sq[None], orientation[None],
        )  # fmt: skip

    def add_steps(
        self, counts: IntArray, t: FloatArray, error: FloatArray, cost: FloatArray, violation: FloatArray,
        saturated: BoolArray, failed: BoolArray, jnorm: FloatArray, dv_sq: FloatArray, orientation: FloatArray,
    ) -> None:  # fmt: skip
        """Count ``K`` tracking steps at times ``t`` (K,) [s], in order: the first ``counts[i]`` of simulation ``i``.

        The arrays are (K, B), one row per step; as ``K`` calls of :meth:`add`, bit for bit (the
        sums of squares are accumulated in step order).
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

    def as_dict(self, sim: int) -> dict[str, float]:
        """Simulation ``sim``'s statistics, as :meth:`StepTally.as_dict`."""
        return {name: float(values[sim]) for name, values in self.values.items()}


def _sequential_sum(start: FloatArray, terms: FloatArray) -> FloatArray:
    """``start + terms[0] + terms[1] + …`` (B,) added in that order, as a running sum does (``terms`` (K, B))."""
    return np.add.accumulate(np.concatenate([start[None], terms]), axis=0)[-1]


def _largest(start: FloatArray, rows: BoolArray, values: FloatArray) -> FloatArray:
    """``fmax`` of ``start`` (B,) and the ``values`` (K, B) where ``rows``: NaN-ignoring, as ``np.fmax`` per step."""
    return np.fmax(start, np.fmax.reduce(np.where(rows, values, np.nan), axis=0))
