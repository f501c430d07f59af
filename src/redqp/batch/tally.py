"""The exact per-run statistics of :class:`~redqp.simulation.trace.StepTally`, for a batch at once."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from redqp.simulation.trace import TIME_TOLERANCE, StepTally

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class BatchTally:
    """``B`` :class:`StepTally` in arrays: the same statistics, one vectorised update per step.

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
        v = self.values
        if not rows.all():  # some simulations have stopped: count the others alone
            index = np.flatnonzero(rows)
            sub = {name: values[index] for name, values in v.items()}
            self._add(
                sub, self.steady_from[index], t, error[index], cost[index], violation[index], saturated[index],
                failed[index], jnorm[index], dv_sq[index], orientation[index],
            )  # fmt: skip
            for name, values in sub.items():
                v[name][index] = values
        else:
            self._add(v, self.steady_from, t, error, cost, violation, saturated, failed, jnorm, dv_sq, orientation)

    def _add(
        self, v: dict[str, FloatArray], steady_from: FloatArray, t: float, error: FloatArray, cost: FloatArray,
        violation: FloatArray, saturated: BoolArray, failed: BoolArray, jnorm: FloatArray, dv_sq: FloatArray,
        orientation: FloatArray,
    ) -> None:  # fmt: skip
        first = v["tracking_steps"] == 0
        if first.any():
            initial = {"cost_initial": cost, "error_initial": error, "velocity_error_sq_initial": dv_sq}
            if self.orientation:
                initial["orientation_initial"] = orientation
            for name, value in initial.items():
                v[name] = np.where(first, value, v[name])
        v["tracking_steps"] += 1
        v["cost_final"][:] = cost
        v["error_final"][:] = error
        v["velocity_error_sq_final"][:] = dv_sq
        if self.orientation:
            v["orientation_final"][:] = orientation
        steady = t >= steady_from
        if steady.all():
            v["steady_steps"] += 1
            v["error_sum_sq"] += error * error
            np.fmax(v["error_max"], error, out=v["error_max"])
            if self.orientation:
                v["orientation_sum_sq"] += orientation * orientation
                np.fmax(v["orientation_max"], orientation, out=v["orientation_max"])
        elif steady.any():
            v["steady_steps"] += steady
            v["error_sum_sq"] += np.where(steady, error * error, 0.0)
            v["error_max"] = np.where(steady, np.fmax(v["error_max"], error), v["error_max"])
            if self.orientation:
                v["orientation_sum_sq"] += np.where(steady, orientation * orientation, 0.0)
                v["orientation_max"] = np.where(
                    steady, np.fmax(v["orientation_max"], orientation), v["orientation_max"]
                )
        np.fmax(v["limit_violation_max"], violation, out=v["limit_violation_max"])
        np.fmax(v["jacobian_norm_max"], jnorm, out=v["jacobian_norm_max"])
        v["saturated"] += saturated
        v["failed"] += failed

    def as_dict(self, sim: int) -> dict[str, float]:
        """Simulation ``sim``'s statistics, as :meth:`StepTally.as_dict`."""
        return {name: float(values[sim]) for name, values in self.values.items()}
