"""The report's figures, drawn with matplotlib's Agg canvas into byte-identical PNG files.

Nothing here touches pyplot or the global backend: each figure is a :class:`matplotlib.figure.Figure`
on its own Agg canvas, drawn under matplotlib's default style (so a user's ``matplotlibrc`` does
not change the output), and saved without the ``Software`` PNG chunk. Same inputs, same bytes.

Per experiment there are five figures: task error norm and secondary cost against tracking time
(every run overlaid: colour = method, line style = α), joint angles with their limits shaded and
torques with their limits (one column per α), and a stroboscopic drawing of the arm along its
path (one panel per method and α), the arm rebuilt from the run's stored config.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import matplotlib as mpl
import mujoco
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from redqp.config.schema import METHODS, OuterConfig, RunConfig
from redqp.simulation.trace import Trace

FloatArray = NDArray[np.float64]

DPI = 100
#: At most this many points per plotted line (traces are decimated by a constant stride).
MAX_POINTS = 2500
#: Arm poses drawn per panel of the stroboscopic figure.
STROBE_POSES = 9
_LINESTYLES = ("-", "--", ":", "-.")
_PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#7f7f7f")
_LIMIT_COLOR = "#d62728"


def method_color(method: str) -> str:
    """A fixed colour per method, the same in every figure."""
    index = METHODS.index(method) if method in METHODS else len(METHODS) + sum(map(ord, method))
    return _PALETTE[index % len(_PALETTE)]


@dataclass
class RunView:
    """One run as the report sees it: its row of ``results.csv`` and its trace (if any)."""

    name: str
    experiment: str
    method: str
    alpha: float
    row: dict[str, str]
    trace: Trace | None = None
    config: RunConfig | None = field(default=None, repr=False)

    @property
    def label(self) -> str:
        return f"{self.method}, α = {self.alpha:g}"


def _alpha_styles(runs: Sequence[RunView]) -> dict[float, str]:
    alphas = list(dict.fromkeys(r.alpha for r in runs))
    return {a: _LINESTYLES[i % len(_LINESTYLES)] for i, a in enumerate(alphas)}


def _tracking(trace: Trace) -> tuple[FloatArray, NDArray[np.bool_]]:
    mask = trace.tracking()
    return trace["t"][mask] - trace.tracking_start, mask


def _stride(n: int) -> int:
    return max(1, math.ceil(n / MAX_POINTS))


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def new_figure(width: float, height: float) -> Figure:
    """An empty figure of ``width`` × ``height`` inches on its own Agg canvas (constrained layout)."""
    return _new_figure(width, height)


def png_bytes(fig: Figure) -> bytes:
    """``fig`` as PNG bytes, without the software chunk (so equal figures give equal bytes)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    return buffer.getvalue()


def style() -> Any:
    """The style every figure is drawn under (matplotlib's defaults, a few sizes changed)."""
    rc: Any = dict(mpl.rcParamsDefault)  # matplotlib types rc keys as literals
    rc["backend"] = "agg"
    rc.update({"font.size": 9, "axes.titlesize": 9, "legend.fontsize": 7, "axes.grid": True, "grid.alpha": 0.3})
    return mpl.rc_context(rc=rc)


def _legend(ax: Axes, outside: bool = False) -> None:
    handles, _labels = ax.get_legend_handles_labels()
    if not handles:
        return
    if outside:  # many runs: keep the curves clear
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    else:
        ax.legend(loc="best", frameon=False, ncols=2 if len(handles) > 6 else 1)


def error_figure(runs: Sequence[RunView], transient: float) -> Figure:
    """Task error norm [m] against tracking time, log scale, transient shaded."""
    fig = _new_figure(9.5, 3.6)
    ax = fig.add_subplot()
    styles = _alpha_styles(runs)
    steady_min = []
    for r in runs:
        if r.trace is None:
            continue
        t, mask = _tracking(r.trace)
        s = _stride(len(t))
        e = r.trace["error_norm"][mask]
        steady = e[(t >= transient) & (e > 0)]
        if steady.size:
            steady_min.append(float(steady.min()))
        ax.plot(t[::s], e[::s], color=method_color(r.method), linestyle=styles[r.alpha], lw=1.1, label=r.label)
    ax.set_yscale("log")
    if steady_min:  # the first samples start near 0 (log scale): show from below the steady errors
        ax.set_ylim(bottom=0.2 * min(steady_min))
    ax.axvspan(0.0, transient, color="0.5", alpha=0.12, lw=0, label="transient (not in metrics)")
    ax.set_xlabel("tracking time [s]")
    ax.set_ylabel("task error norm ‖x̃‖ [m]")
    _legend(ax, outside=True)
    return fig


def cost_figure(runs: Sequence[RunView], cost: str, unit: str) -> Figure:
    """Secondary cost against tracking time; log scale when positive and spanning > 20×."""
    fig = _new_figure(9.5, 3.6)
    ax = fig.add_subplot()
    styles = _alpha_styles(runs)
    values = []
    for r in runs:
        if r.trace is None:
            continue
        t, mask = _tracking(r.trace)
        s = _stride(len(t))
        c = r.trace["cost"][mask]
        values.append(c[np.isfinite(c)])
        ax.plot(t[::s], c[::s], color=method_color(r.method), linestyle=styles[r.alpha], lw=1.1, label=r.label)
    every = np.concatenate(values) if values else np.array([])
    if every.size and np.all(every > 0) and every.max() / every.min() > 20:
        ax.set_yscale("log")
    ax.set_xlabel("tracking time [s]")
    ax.set_ylabel(f"{cost} H(q)" + (f" [{unit}]" if unit else ""))
    _legend(ax, outside=True)
    return fig


def _by_alpha(runs: Sequence[RunView]) -> list[tuple[float, list[RunView]]]:
    alphas = list(dict.fromkeys(r.alpha for r in runs))
    return [(a, [r for r in runs if r.alpha == a and r.trace is not None]) for a in alphas]


def _joint_grid(runs: Sequence[RunView]) -> tuple[Figure, NDArray[Any], list[tuple[float, list[RunView]]], list[str]]:
    groups = _by_alpha(runs)
    first = next(r.trace for _, g in groups for r in g if r.trace is not None)
    assert first is not None
    names = list(first.meta.get("joint_names") or [f"q{i + 1}" for i in range(first["q"].shape[1])])
    n = len(names)
    fig = _new_figure(3.2 * len(groups) + 1.0, 1.9 * n + 0.6)
    axes = np.asarray(fig.subplots(n, len(groups), sharex=True, squeeze=False))
    return fig, axes, groups, names


def joints_figure(runs: Sequence[RunView]) -> Figure:
    """Joint angles [deg] against tracking time; outside the joint range shaded red."""
    fig, axes, groups, names = _joint_grid(runs)
    for col, (alpha, group) in enumerate(groups):
        for j, name in enumerate(names):
            ax = axes[j, col]
            lo, hi = math.inf, -math.inf
            for r in group:
                assert r.trace is not None
                t, mask = _tracking(r.trace)
                s = _stride(len(t))
                q = np.degrees(r.trace["q"][mask, j])
                lo, hi = min(lo, float(q.min())), max(hi, float(q.max()))
                ax.plot(t[::s], q[::s], color=method_color(r.method), lw=1.1, label=r.method)
            meta = group[0].trace.meta if group and group[0].trace is not None else {}
            lower = math.degrees(meta["lower"][j]) if "lower" in meta else -math.inf
            upper = math.degrees(meta["upper"][j]) if "upper" in meta else math.inf
            finite = [v for v in (lower, upper) if math.isfinite(v)]
            span_lo, span_hi = min([lo, *finite]), max([hi, *finite])
            pad = 0.08 * max(span_hi - span_lo, 1.0)
            ax.set_ylim(span_lo - pad, span_hi + pad)
            if math.isfinite(upper):
                ax.axhspan(upper, span_hi + pad, color=_LIMIT_COLOR, alpha=0.15, lw=0)
                ax.axhline(upper, color=_LIMIT_COLOR, lw=0.8)
            if math.isfinite(lower):
                ax.axhspan(span_lo - pad, lower, color=_LIMIT_COLOR, alpha=0.15, lw=0)
                ax.axhline(lower, color=_LIMIT_COLOR, lw=0.8)
            ax.set_ylabel(f"{name} [deg]")
            if j == 0:
                ax.set_title(f"α = {alpha:g}")
            if j == len(names) - 1:
                ax.set_xlabel("tracking time [s]")
        if col == 0:
            _legend(axes[0, 0])
    return fig


def torques_figure(runs: Sequence[RunView]) -> Figure:
    """Applied torques [N m] against tracking time; beyond the motor limits shaded red."""
    fig, axes, groups, names = _joint_grid(runs)
    for col, (alpha, group) in enumerate(groups):
        for j, name in enumerate(names):
            ax = axes[j, col]
            peak = 0.0
            for r in group:
                assert r.trace is not None
                t, mask = _tracking(r.trace)
                s = _stride(len(t))
                tau = r.trace["tau_applied"][mask, j]
                peak = max(peak, float(np.max(np.abs(tau))) if tau.size else 0.0)
                ax.plot(t[::s], tau[::s], color=method_color(r.method), lw=1.0, label=r.method)
            meta = group[0].trace.meta if group and group[0].trace is not None else {}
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
            ax.set_title((f"α = {alpha:g}; " if j == 0 else "") + f"{name}: {limit_text}", fontsize=8)
            if j == len(names) - 1:
                ax.set_xlabel("tracking time [s]")
        if col == 0:
            _legend(axes[0, 0])
    return fig


def _robot_of(config: RunConfig) -> Any:
    """The run's robot rebuilt from its config (the outer loop replaced: only the arm is needed)."""
    from redqp.config.build import build

    plain = config.model_copy(update={"outer": OuterConfig()})
    return build(plain).robot


def arm_points(robot: Any, q: FloatArray) -> FloatArray:
    """World positions of the joint axes and the end-effector site at ``q``, shape (n + 1, 3)."""
    data = mujoco.MjData(robot.mj_model)
    data.qpos[robot.qpos_adr] = q
    mujoco.mj_kinematics(robot.mj_model, data)
    anchors = data.xanchor[robot.joint_ids]
    return np.vstack([anchors, data.site_xpos[robot.site_id]])


def _projection(robot: Any, points: FloatArray) -> tuple[FloatArray, tuple[str, str]]:
    """A 3×2 map onto the drawing plane: the task plane of a planar arm, else the principal plane."""
    plane = getattr(robot.task, "plane", None)
    if isinstance(plane, str):
        axes = np.zeros((3, 2))
        for k, c in enumerate(plane):
            axes["xyz".index(c), k] = 1.0
        return axes, (f"{plane[0]} [m]", f"{plane[1]} [m]")
    centred = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    basis = vt[:2].T.copy()
    for k in range(2):  # a deterministic sign: the largest component positive
        if basis[np.argmax(np.abs(basis[:, k])), k] < 0:
            basis[:, k] *= -1
    return basis, ("principal axis 1 [m]", "principal axis 2 [m]")


def strobe_figure(runs: Sequence[RunView]) -> Figure | None:
    """The arm at evenly spaced instants along its path, one panel per method (rows) and α (columns).

    Returns ``None`` when no run of the experiment has both a trace and a config to rebuild from.
    """
    usable = [r for r in runs if r.trace is not None and r.config is not None]
    if not usable:
        return None
    methods = list(dict.fromkeys(r.method for r in usable))
    alphas = list(dict.fromkeys(r.alpha for r in usable))
    robot = _robot_of(usable[0].config)  # type: ignore[arg-type]
    poses: dict[str, list[FloatArray]] = {}
    for r in usable:
        assert r.trace is not None
        assert r.config is not None
        arm = robot if r.config.robot == usable[0].config.robot else _robot_of(r.config)  # type: ignore[union-attr]
        _, mask = _tracking(r.trace)
        q = r.trace["q"][mask]
        picks: list[int] = np.linspace(0, len(q) - 1, STROBE_POSES).round().astype(int).tolist() if len(q) else []
        poses[r.name] = [arm_points(arm, q[k]) for k in picks]
    every = np.vstack([p for ps in poses.values() for p in ps])
    basis, labels = _projection(robot, every)
    flat = every @ basis
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    pad = 0.06 * float(np.max(hi - lo))
    aspect = float((hi[1] - lo[1] + 2 * pad) / (hi[0] - lo[0] + 2 * pad))
    panel = 2.7
    fig = _new_figure(panel * len(alphas) + 0.6, (panel * min(max(aspect, 0.3), 2.0) + 0.45) * len(methods) + 0.3)
    axes = np.asarray(fig.subplots(len(methods), len(alphas), squeeze=False, sharex=True, sharey=True))
    for r in usable:
        ax = axes[methods.index(r.method), alphas.index(r.alpha)]
        assert r.trace is not None
        _, mask = _tracking(r.trace)
        step = _stride(int(np.count_nonzero(mask)))
        for key, colour, width, dash in (("x_d", "0.55", 1.0, "--"), ("x", method_color(r.method), 0.8, "-")):
            path = r.trace[key][mask][::step]
            if path.size:
                flat2 = path[:, :2] if path.shape[1] == 2 else path[:, :3] @ basis
                ax.plot(flat2[:, 0], flat2[:, 1], color=colour, lw=width, ls=dash)
        count = len(poses[r.name])
        for k, pts in enumerate(poses[r.name]):
            p2 = pts @ basis
            shade = 0.25 + 0.75 * (k / max(count - 1, 1))
            ax.plot(p2[:, 0], p2[:, 1], "-o", color=method_color(r.method), alpha=shade, lw=1.4, ms=2.5)
        ax.plot(*(every[:1] @ basis)[0], "ks", ms=4)
        ax.set_aspect("equal")
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_title(r.label)
    for ax in axes[-1, :]:
        ax.set_xlabel(labels[0])
    for ax in axes[:, 0]:
        ax.set_ylabel(labels[1])
    for i, m in enumerate(methods):
        for j, a in enumerate(alphas):
            if not any(r.method == m and r.alpha == a for r in usable):
                axes[i, j].set_visible(False)
    return fig
