r"""Scalar metrics of one run, and the statuses they earn it.

Every metric is taken over the tracking phase (``t ≥ tracking_start``); the three error metrics
further skip the first ``transient`` seconds of tracking (``RunConfig.transient``, 1 s by
default), so that they measure steady tracking rather than the start-up:

.. math::
    e_\mathrm{rms} = \sqrt{\tfrac{1}{N}\textstyle\sum_k \|\tilde x_k\|^2}, \qquad
    e_\mathrm{max} = \max_k \|\tilde x_k\|, \qquad
    e_\mathrm{final} = \|\tilde x_{N}\| \qquad (t_k \ge t_\mathrm{track} + t_\mathrm{transient})

with ``x̃`` the position rows of the task error [m]; a pose task's orientation rows (the world
rotation vector ``ω`` [rad]) get the same three statistics of ``‖ω‖`` apart, in radians, rather
than one norm of a vector mixing metres and radians (NaN for tasks without orientation).

Errors, costs, violations, saturation, fallbacks and ``max ‖J‖`` come from the trace's
:attr:`~redqp.simulation.trace.Trace.summary`, accumulated over every control step while the run
went, so they are exact whatever ``trace.every`` is. The solve-time percentiles and the
Lyapunov function's rising fraction use the recorded rows: with ``trace.every: N`` they are
estimates from every N-th step (the rising fraction then compares steps N apart).

**Stability along the run.** The paper's §3.1 proves the two-loop controller stable with a
Lyapunov function whose typeset form is lost; the form used here is a reconstruction,

.. math::
    V = \tfrac12 \tilde x^\top \tilde x + \tfrac12 \gamma\, \tilde v^\top \tilde v
      = \tfrac12 (\|\tilde x_p\|^2 + \|\omega\|^2) + \tfrac12 \gamma\, \tilde v^\top \tilde v, \qquad
    \tilde v = v_d - \dot q, \qquad
    \dot V < 0 \ \text{ if }\ \gamma > \gamma_\mathrm{min} = \frac{k_J^2}{4\,\lambda_\mathrm{min}(K)\,
    \lambda_\mathrm{min}(K_v)}, \quad \|J(q)\| \le k_J,

evaluated with ``k_J`` the largest spectral norm of ``J`` met during tracking and
``γ = 2 γ_min`` (twice the bound: inside the region where the cross term is dominated, not on
its edge). With the exact model the estimate holds; a rising fraction far from 0 says the
closed loop is not behaving like the analysed one (model error, saturation, limits, delays).
``V`` takes the whole task error ``x̃``: for a pose task it adds squared metres and squared
radians, as the analysed ``V`` does for any task whose rows mix units (inherent to it, kept).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from redqp.collision.audit import length_text
from redqp.config.schema import RunConfig
from redqp.errors import ResultsError
from redqp.resolvers.methods import method_spec
from redqp.results.columns import RunMetrics
from redqp.simulation.tally import TALLIED, TIME_TOLERANCE, Tally
from redqp.simulation.trace import Trace
from redqp.status import RunStatus


def _summary(trace: Trace, transient: float) -> dict[str, float]:
    """The trace's step statistics for ``transient``; recounted from the rows when absent."""
    summary = trace.summary
    if summary and abs(summary["transient"] - transient) <= TIME_TOLERANCE:
        return summary
    if int(trace.meta.get("every", 1)) != 1:
        raise ResultsError(
            f"the trace records every {trace.meta['every']}-th step and its statistics are for transient "
            f"{summary.get('transient')} s; metrics for transient {transient} s need the run again"
        )
    orientation = trace["orientation_error"]
    oriented = not np.isnan(orientation).all()
    tally = Tally(1, trace.tracking_start, transient, oriented)
    tracking = trace.tracking()
    tally.count_rows({name: trace[name][tracking][:, None] for name in TALLIED}, [np.count_nonzero(tracking)])
    summary = tally.as_dict()
    if np.isnan(trace["jacobian_norm"]).any():  # a trace written before the Jacobian norm was recorded
        summary["jacobian_norm_max"] = math.nan
    return summary


def has_ranges(trace: Trace) -> bool:
    """Whether any joint of the run's arm has a range (``trace.meta`` lower/upper; True when not recorded)."""
    bounds = [*trace.meta.get("lower", [0.0]), *trace.meta.get("upper", [0.0])]
    return any(math.isfinite(float(b)) for b in bounds)


def compute_metrics(trace: Trace, transient: float) -> RunMetrics:
    """Metrics of ``trace``, the error metrics skipping ``transient`` [s] of tracking.

    Args:
        trace: A recorded run (possibly cut short by a divergence).
        transient: Tracking time excluded from the error metrics [s].

    Raises:
        ResultsError: A decimated trace asked for another transient than it was run with.
    """
    nan = math.nan
    tracking = trace.tracking()
    s = _summary(trace, transient)
    steps = int(s["tracking_steps"])
    audit = trace.meta.get("collision") or {}
    collision = {
        "min_distance": float(audit.get("min_distance", nan)),
        "contact_time": float(audit.get("contact_time", nan)),
        "influence_time": float(audit.get("influence_time", nan)),
    }
    if steps == 0 or not np.any(tracking):
        return RunMetrics(**{**RunMetrics.empty().as_dict(), **collision})  # type: ignore[arg-type]
    steady = int(s["steady_steps"])
    solve = trace["solve_time"][tracking] * 1e6
    period = float(trace.meta.get("control_period", 0.0))
    k_j = s["jacobian_norm_max"]
    gamma_min = k_j * k_j / (4.0 * float(trace.meta.get("gain_min", nan)) * float(trace.meta.get("kv_min", nan)))
    gamma = 2.0 * gamma_min
    rows_steady = trace["t"][tracking] >= trace.tracking_start + transient - TIME_TOLERANCE
    v_steady = _lyapunov(trace, gamma)[tracking][rows_steady]
    # NaN for tasks without orientation, absent from summaries written before it was counted
    oriented = not math.isnan(s.get("orientation_max", nan))
    # V takes the whole ‖x̃‖² = ‖x̃_p‖² + ‖ω‖²
    orient_sq_initial = s["orientation_initial"] ** 2 if oriented else 0.0
    orient_sq_final = s["orientation_final"] ** 2 if oriented else 0.0
    return RunMetrics(
        rms_error=math.sqrt(s["error_sum_sq"] / steady) if steady else nan,
        max_error=s["error_max"] if steady else nan,
        final_error=s["error_final"],
        cost_initial=s["cost_initial"],
        cost_final=s["cost_final"],
        max_limit_violation=s["limit_violation_max"] if has_ranges(trace) else nan,
        saturation_fraction=s["saturated"] / steps,
        solver_failures=int(s["failed"]),
        solve_time_median_us=float(np.median(solve)),
        solve_time_p99_us=float(np.percentile(solve, 99)),
        tracked_s=steps * period,
        lyapunov_initial=0.5 * (s["error_initial"] ** 2 + orient_sq_initial + gamma * s["velocity_error_sq_initial"]),
        lyapunov_final=0.5 * (s["error_final"] ** 2 + orient_sq_final + gamma * s["velocity_error_sq_final"]),
        lyapunov_rising_fraction=float(np.mean(np.diff(v_steady) > 0.0)) if len(v_steady) > 1 else nan,
        max_jacobian_norm=k_j,
        gain_condition_gamma_min=gamma_min,
        rms_orientation_error=math.sqrt(s["orientation_sum_sq"] / steady) if oriented and steady else nan,
        max_orientation_error=s["orientation_max"] if oriented and steady else nan,
        final_orientation_error=s["orientation_final"] if oriented else nan,
        **collision,
    )


def _lyapunov(trace: Trace, gamma: float) -> np.ndarray:
    """``V = ½‖x̃‖² + ½ γ ‖v_d − q̇‖²`` at every recorded row, ``‖x̃‖² = ‖x̃_p‖² + ‖ω‖²`` for a pose."""
    error = trace["error_norm"]
    error_sq = error * error
    orientation = trace["orientation_error"]
    if not np.isnan(orientation).all():
        error_sq = error_sq + orientation * orientation
    v_tilde = trace["v_d"] - trace["qd"]
    return np.asarray(0.5 * error_sq + 0.5 * gamma * np.einsum("ij,ij->i", v_tilde, v_tilde))


def promises_limits(config: RunConfig) -> bool:
    """Whether the run's outer loop promises to keep the joint ranges.

    A QP outer loop or mink with a ``position`` or ``velocity_damper`` limit does; the
    pseudoinverses (which only steer away from limits through the cost) and velocity or
    acceleration bounds alone do not (mink takes only the ``position`` one).
    """
    oc = config.outer
    promised = method_spec(oc.method).promises_limits  # see redqp.resolvers.methods
    return any(lc.type in promised for lc in oc.limits)


def judge(
    metrics: RunMetrics,
    config: RunConfig,
    ended: RunStatus = RunStatus.OK,
    why: str = "",
    collision: dict[str, Any] | None = None,
) -> tuple[frozenset[RunStatus], str]:
    """Every status a run earns, and the human text of why (empty when ``ok``).

    Args:
        metrics: The run's metrics.
        config: Its config (``metrics:`` thresholds, method and limits).
        ended: How the simulation ended (:attr:`Trace.status`).
        why: The simulation's own detail (:attr:`Trace.detail`), e.g. a divergence or MuJoCo warning.
        collision: The plant audit's record (``trace.meta["collision"]``,
            :meth:`redqp.collision.audit.CollisionAudit.summary`), or ``None`` when not audited.

    Returns:
        The flags (see :func:`redqp.status.format_flags`) and the detail text.
    """
    mc = config.metrics
    flags: set[RunStatus] = set() if ended is RunStatus.OK else {ended}
    details = [why] if why else []
    if collision and collision.get("collided"):
        flags.add(RunStatus.COLLIDED)
        details.append(str(collision.get("detail", "collided")))
    oriented = not math.isnan(metrics.max_orientation_error)
    if metrics.max_error > mc.tracking_tolerance:
        flags.add(RunStatus.LOST_TRACKING)
        what = "max position error" if oriented else "max error"
        details.append(f"{what} {length_text(metrics.max_error)} > tolerance {length_text(mc.tracking_tolerance)}")
    if oriented and metrics.max_orientation_error > mc.orientation_tolerance:
        flags.add(RunStatus.LOST_TRACKING)
        details.append(
            f"max orientation error {metrics.max_orientation_error:.3g} rad "
            f"> tolerance {mc.orientation_tolerance:g} rad"
        )
    if promises_limits(config) and metrics.max_limit_violation > mc.limit_tolerance:
        flags.add(RunStatus.LIMIT_VIOLATED)
        details.append(
            f"joint range exceeded by {metrics.max_limit_violation:.3g} rad > tolerance {mc.limit_tolerance:g} rad"
        )
    steps = round(metrics.tracked_s / config.control_period) if metrics.tracked_s > 0 else 0
    if steps and metrics.solver_failures > mc.fallback_fraction * steps:
        flags.add(RunStatus.SOLVER_DEGRADED)
        details.append(
            f"solver fell back on {metrics.solver_failures} of {steps} steps "
            f"({metrics.solver_failures / steps:.1%} > {mc.fallback_fraction:.1%})"
        )
    return frozenset(flags), "; ".join(details)
