r"""Scalar metrics of one run, computed from its :class:`~redqp.simulation.trace.Trace`.

Every metric is taken over the tracking phase (``t ≥ tracking_start``); the three error metrics
further skip the first ``transient`` seconds of tracking (``RunConfig.transient``, 1 s by
default), so that they measure steady tracking rather than the start-up:

.. math::
    e_\mathrm{rms} = \sqrt{\tfrac{1}{N}\textstyle\sum_k \|\tilde x_k\|^2}, \qquad
    e_\mathrm{max} = \max_k \|\tilde x_k\|, \qquad
    e_\mathrm{final} = \|\tilde x_{N}\| \qquad (t_k \ge t_\mathrm{track} + t_\mathrm{transient})
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from redqp.simulation.trace import Trace

#: Tolerance on the sample times [s] when splitting the trace at the transient.
_TIME_TOLERANCE = 1e-9


@dataclass(frozen=True)
class RunMetrics:
    """The scalar results of one run (NaN where a quantity does not exist).

    Attributes:
        rms_error: RMS task error norm after the transient [m].
        max_error: Largest task error norm after the transient [m].
        final_error: Task error norm at the last recorded step [m].
        cost_initial: Secondary cost ``H(q)`` at the start of tracking (cost unit).
        cost_final: ``H(q)`` at the last recorded step.
        max_limit_violation: Largest distance of a joint beyond its range on the plant, over
            tracking [rad]; 0 when the plant stays inside.
        saturation_fraction: Fraction of tracking steps with at least one motor saturated.
        solver_failures: Number of tracking steps where the outer loop failed and fell back.
        solve_time_median_us: Median outer-loop compute time per step [µs].
        solve_time_p99_us: 99th percentile of the outer-loop compute time [µs].
        tracked_s: Tracking time actually simulated [s] (shorter than the duration if the run
            diverged).
    """

    rms_error: float
    max_error: float
    final_error: float
    cost_initial: float
    cost_final: float
    max_limit_violation: float
    saturation_fraction: float
    solver_failures: int
    solve_time_median_us: float
    solve_time_p99_us: float
    tracked_s: float

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)


def compute_metrics(trace: Trace, transient: float) -> RunMetrics:
    """Metrics of ``trace``, the error metrics skipping ``transient`` [s] of tracking.

    Args:
        trace: A recorded run (possibly cut short by a divergence).
        transient: Tracking time excluded from the error metrics [s].
    """
    nan = math.nan
    t = trace["t"]
    tracking = trace.tracking()
    if not np.any(tracking):
        return RunMetrics(nan, nan, nan, nan, nan, nan, nan, 0, nan, nan, 0.0)
    steady = t >= trace.tracking_start + transient - _TIME_TOLERANCE
    error = trace["error_norm"]
    if np.any(steady):
        e = error[steady]
        rms, worst = float(np.sqrt(np.mean(e**2))), float(np.max(e))
    else:
        rms = worst = nan
    cost = trace["cost"][tracking]
    solve = trace["solve_time"][tracking] * 1e6
    period = float(trace.meta.get("control_period", t[1] - t[0] if len(t) > 1 else 0.0))
    return RunMetrics(
        rms_error=rms,
        max_error=worst,
        final_error=float(error[tracking][-1]),
        cost_initial=float(cost[0]),
        cost_final=float(cost[-1]),
        max_limit_violation=float(np.max(trace["limit_violation"][tracking])),
        saturation_fraction=float(np.mean(trace["saturated"][tracking])),
        solver_failures=int(np.count_nonzero(trace["failed"][tracking])),
        solve_time_median_us=float(np.median(solve)),
        solve_time_p99_us=float(np.percentile(solve, 99)),
        tracked_s=float(np.count_nonzero(tracking) * period),
    )
