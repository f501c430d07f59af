"""The report's time-series figures: task error, joint-space difference, cost, joints, torques.

Each figure draws the decimated traces of :mod:`redqp.report.plotdata` against tracking time,
one column of panels per α, every method in its fixed style (:func:`redqp.report.canvas.method_style`),
so methods whose curves coincide stay distinguishable; the ``difference`` figure shows, on a log
scale, how far each method's joint angles are from the pseudoinverse's at the same α. Angles are
in degrees throughout. The arm itself is drawn by :mod:`redqp.report.strobe`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

from redqp.report.canvas import method_style, new_figure
from redqp.report.runs import RunView
from redqp.simulation.trace import Trace

FloatArray = NDArray[np.float64]

#: The method every other is compared with in the difference figure.
REFERENCE_METHOD = "pseudoinverse"
#: Differences below this [deg] are drawn at it (the log scale needs a floor).
DIFFERENCE_FLOOR_DEG = 1e-9
_LIMIT_COLOR = "#d62728"


def tracking_time(trace: Trace) -> FloatArray:
    """The trace's times from the start of tracking [s]."""
    return np.asarray(trace["t"], dtype=float) - trace.tracking_start


@dataclass(frozen=True)
class _Panel:
    """One panel drawn: its axes, its α, row and column, and each run's trace with the curve drawn from it."""

    ax: Axes
    alpha: float
    row: int
    column: int
    traces: list[Trace]
    curves: list[FloatArray]


def legend_outside(ax: Axes, sources: Iterable[Axes] = ()) -> None:
    """The legend of ``ax``, one entry per label, outside on the right (many runs: the curves stay clear).

    With ``sources``, the entries are those of every axes in it (in order), not of ``ax`` alone.
    """
    handles: list[Any] = []
    labels: list[str] = []
    for source in list(sources) or [ax]:
        more_handles, more_labels = source.get_legend_handles_labels()
        handles += more_handles
        labels += more_labels
    if handles:
        unique = dict(zip(labels, handles, strict=True))
        ax.legend(unique.values(), unique.keys(), loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)


def panels_per_alpha(
    runs: Sequence[RunView], rows: int, height: float, curve: Callable[[Trace, int], FloatArray]
) -> tuple[Figure, NDArray[Any], list[_Panel]]:
    """One column per α, ``rows`` rows; in the panel of row j every run's ``curve(trace, j)``.

    Every panel gets the tracking-time axis (in the last row) and its α as title (in the first);
    the y labels, the bands and the legend are the caller's.
    """
    alphas = list(dict.fromkeys(r.alpha for r in runs))
    fig = new_figure(2.9 * len(alphas) + 1.5, height * rows + 0.5)
    axes = np.asarray(fig.subplots(rows, len(alphas), sharex=True, squeeze=False))
    panels = []
    for col, alpha in enumerate(alphas):
        group = [r for r in runs if r.alpha == alpha and r.trace is not None]
        traces = [r.trace for r in group if r.trace is not None]
        for j in range(rows):
            ax = axes[j, col]
            curves = [curve(trace, j) for trace in traces]
            for r, trace, values in zip(group, traces, curves, strict=True):
                ax.plot(tracking_time(trace), values, label=r.method, **method_style(r.method))
            if j == 0:
                ax.set_title(f"α = {alpha:g}")
            if j == rows - 1:
                ax.set_xlabel("tracking time [s]")
            panels.append(_Panel(ax, alpha, j, col, traces, curves))
    return fig, axes, panels


def _field(name: str) -> Callable[[Trace, int], FloatArray]:
    """The curve of a per-step scalar field, the same in every row."""
    return lambda trace, _: np.asarray(trace[name], dtype=float)


def _joint_field(
    name: str, scale: Callable[[FloatArray], FloatArray] = np.asarray
) -> Callable[[Trace, int], FloatArray]:
    """The curve of joint j of a per-joint field in row j, through ``scale`` (e.g. :func:`numpy.degrees`)."""
    return lambda trace, j: scale(np.asarray(trace[name][:, j], dtype=float))


def oriented(runs: Sequence[RunView]) -> bool:
    """Whether the runs' plot data hold an orientation error (pose tasks; NaN or absent otherwise)."""
    return any(
        r.trace is not None
        and "orientation_error" in r.trace.data
        and bool(np.isfinite(r.trace["orientation_error"]).any())
        for r in runs
    )


#: The y labels of the error figure's rows: the whole task error, or a pose task's two parts.
ERROR_LABELS = ("task error norm ‖x̃‖ [m]",)
POSE_ERROR_LABELS = ("position error ‖p_d − p‖ [m]", "orientation error ‖ω‖ [rad]")


def error_figure(runs: Sequence[RunView], transient: float) -> Figure:
    """Task error norm against tracking time, log scale, one panel per α, transient shaded.

    A pose task gets two rows: the position error [m] and, under it, the orientation error ‖ω‖
    [rad] (the rotation vector of R_d Rᵀ), each with its own scale.
    """
    labels = POSE_ERROR_LABELS if oriented(runs) else ERROR_LABELS
    fields = ("error_norm", "orientation_error")

    def curve(trace: Trace, row: int) -> FloatArray:
        return np.asarray(trace[fields[row]], dtype=float)

    fig, axes, panels = panels_per_alpha(runs, len(labels), 3.0 if len(labels) == 1 else 2.2, curve)
    for panel in panels:
        steady = [
            e[(tracking_time(tr) >= transient) & (e > 0)] for tr, e in zip(panel.traces, panel.curves, strict=True)
        ]
        steady_min = [float(s.min()) for s in steady if s.size]
        panel.ax.set_yscale("log")
        if steady_min:  # the first samples start near 0 (log scale): show from below the steady errors
            panel.ax.set_ylim(bottom=0.2 * min(steady_min))
        panel.ax.axvspan(0.0, transient, color="0.5", alpha=0.12, lw=0, label="transient (not in metrics)")
        if panel.column == 0:
            panel.ax.set_ylabel(labels[panel.row])
    legend_outside(axes[0, -1])
    return fig


def difference_figure(runs: Sequence[RunView]) -> Figure | None:
    """‖q − q_pinv‖ [deg] against tracking time (log scale), one panel per α; ``None`` without pairs.

    q_pinv is the joint angle vector of the pseudoinverse run with the same α (and swept settings),
    taken at the same control step before decimation.
    """
    paired = [r for r in runs if r.trace is not None and r.method != REFERENCE_METHOD and "q_diff" in r.trace.data]
    paired = [r for r in paired if np.any(np.isfinite(r.trace["q_diff"]))]  # type: ignore[index]
    if not paired:
        return None

    def floored(trace: Trace, _: int) -> FloatArray:
        return np.maximum(np.degrees(np.asarray(trace["q_diff"], dtype=float)), DIFFERENCE_FLOOR_DEG)

    fig, axes, panels = panels_per_alpha(paired, 1, 2.6, floored)
    for panel in panels:
        panel.ax.set_yscale("log")
        panel.ax.set_ylim(bottom=0.5 * DIFFERENCE_FLOOR_DEG)
        if panel.column == 0:
            panel.ax.set_ylabel("‖q − q_pinv‖ [deg]")
    legend_outside(axes[0, -1])
    return fig


def cost_figure(runs: Sequence[RunView], cost: str, unit: str) -> Figure:
    """Secondary cost against tracking time, one panel per α; log scale when positive and spanning > 20×."""
    fig, axes, panels = panels_per_alpha(runs, 1, 2.8, _field("cost"))
    for panel in panels:
        values = [c[np.isfinite(c)] for c in panel.curves]
        every = np.concatenate(values) if values else np.array([])
        if every.size and np.all(every > 0) and every.max() / every.min() > 20:
            panel.ax.set_yscale("log")
        if panel.column == 0:
            panel.ax.set_ylabel(f"{cost} H(q)" + (f" [{unit}]" if unit else ""))
    legend_outside(axes[0, -1])
    return fig


def _joint_names(runs: Sequence[RunView]) -> list[str]:
    first = next(r.trace for r in runs if r.trace is not None)
    return list(first.meta.get("joint_names") or [f"q{i + 1}" for i in range(first["q"].shape[1])])


def _meta(panel: _Panel) -> dict[str, Any]:
    return panel.traces[0].meta if panel.traces else {}


#: A joint panel spans at least this much [deg] (a joint that barely moves is not drawn as noise).
MIN_JOINT_SPAN_DEG = 1.0
#: A joint range's bound is drawn when it lies within this many motion spans of the motion.
NEAR_BOUND_SPANS = 1.0


@dataclass(frozen=True)
class JointView:
    """What a joint panel shows: its y-range [deg] and which bounds of the joint's range it draws."""

    bottom: float
    top: float
    lower: bool
    upper: bool


def joint_view(lo: float, hi: float, lower: float, upper: float) -> JointView:
    """The y-range [deg] of a joint panel showing the motion ``lo … hi`` and the bounds near it.

    The panel is scaled to the motion, whose span is ``s = max(hi − lo, MIN_JOINT_SPAN_DEG)``: a
    bound of the joint's range ``[lower, upper]`` [deg] (infinite: none) is drawn when it lies at
    most ``NEAR_BOUND_SPANS · s`` beyond the motion, or inside it (a violation), and the panel then
    reaches it; farther bounds are left out, so a 7-dof arm's few degrees of motion are not a flat
    line in a ±170° range. The panel adds 8 % of its span on both sides.
    """
    span = max(hi - lo, MIN_JOINT_SPAN_DEG)
    near = NEAR_BOUND_SPANS * span
    draw_lower = math.isfinite(lower) and lower >= lo - near
    draw_upper = math.isfinite(upper) and upper <= hi + near
    shown = [lo, hi, *([lower] if draw_lower else []), *([upper] if draw_upper else [])]
    bottom, top = min(shown), max(shown)
    centre = 0.5 * (bottom + top)
    half = 0.5 * max(top - bottom, MIN_JOINT_SPAN_DEG)
    pad = 0.16 * half
    return JointView(centre - half - pad, centre + half + pad, draw_lower, draw_upper)


def range_text(lower: float, upper: float) -> str:
    """A joint range [deg] for a panel title, to 0.1°: ``range -150 … 150°``, or ``no range``."""
    if not (math.isfinite(lower) or math.isfinite(upper)):
        return "no range"
    return f"range {round(lower, 1) + 0.0:g} … {round(upper, 1) + 0.0:g}°"


def joints_figure(runs: Sequence[RunView]) -> Figure:
    """Joint angles [deg] against tracking time, scaled to the motion (:func:`joint_view`), beyond bounds red."""
    names = _joint_names(runs)
    fig, axes, panels = panels_per_alpha(
        runs, len(names), 1.6, lambda trace, j: np.degrees(np.asarray(trace["q"][:, j], dtype=float))
    )
    for panel in panels:
        j, ax, meta = panel.row, panel.ax, _meta(panel)
        lo = min((float(q.min()) for q in panel.curves), default=0.0)
        hi = max((float(q.max()) for q in panel.curves), default=0.0)
        lower = math.degrees(meta["lower"][j]) if "lower" in meta else -math.inf
        upper = math.degrees(meta["upper"][j]) if "upper" in meta else math.inf
        view = joint_view(lo, hi, lower, upper)
        ax.set_ylim(view.bottom, view.top)
        if view.upper:
            ax.axhspan(upper, view.top, color=_LIMIT_COLOR, alpha=0.15, lw=0)
            ax.axhline(upper, color=_LIMIT_COLOR, lw=0.8)
        if view.lower:
            ax.axhspan(view.bottom, lower, color=_LIMIT_COLOR, alpha=0.15, lw=0)
            ax.axhline(lower, color=_LIMIT_COLOR, lw=0.8)
        ax.set_ylabel(f"{names[j]} [deg]")
        ax.set_title(
            (f"α = {panel.alpha:g}; " if j == 0 else "") + f"{names[j]}: {range_text(lower, upper)}", fontsize=8
        )
    legend_outside(axes[0, -1])
    return fig


def torques_figure(runs: Sequence[RunView]) -> Figure:
    """Applied torques [N m] against tracking time; beyond the motor limits shaded red."""
    names = _joint_names(runs)
    fig, axes, panels = panels_per_alpha(
        runs, len(names), 1.6, lambda trace, j: np.asarray(trace["tau_applied"][:, j], dtype=float)
    )
    for panel in panels:
        j, ax, meta = panel.row, panel.ax, _meta(panel)
        peak = max((float(np.max(np.abs(tau))) for tau in panel.curves if tau.size), default=0.0)
        limit = float(meta["torque_limits"][j]) if "torque_limits" in meta else math.inf
        top = 1.15 * max(peak, 1e-9)
        if math.isfinite(limit) and limit < 1.6 * top:
            top = 1.1 * max(limit, peak)
        ax.set_ylim(-top, top)
        if math.isfinite(limit) and limit < top:
            ax.axhspan(limit, top, color=_LIMIT_COLOR, alpha=0.15, lw=0)
            ax.axhspan(-top, -limit, color=_LIMIT_COLOR, alpha=0.15, lw=0)
        limit_text = f"limit ±{limit:g} N m" if math.isfinite(limit) else "no limit"
        ax.set_ylabel(f"τ{j + 1} [N m]")
        ax.set_title((f"α = {panel.alpha:g}; " if j == 0 else "") + f"{names[j]}: {limit_text}", fontsize=8)
    legend_outside(axes[0, -1])
    return fig


__all__ = [
    "DIFFERENCE_FLOOR_DEG",
    "ERROR_LABELS",
    "MIN_JOINT_SPAN_DEG",
    "NEAR_BOUND_SPANS",
    "POSE_ERROR_LABELS",
    "REFERENCE_METHOD",
    "JointView",
    "cost_figure",
    "difference_figure",
    "error_figure",
    "joint_view",
    "joints_figure",
    "oriented",
    "range_text",
    "torques_figure",
    "tracking_time",
]
