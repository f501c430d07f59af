"""The report's figures, drawn with matplotlib's Agg canvas into byte-identical PNG files.

Nothing here touches pyplot or the global backend: each figure is a :class:`matplotlib.figure.Figure`
on its own Agg canvas, drawn under matplotlib's default style (so a user's ``matplotlibrc`` does
not change the output; the font is the DejaVu Sans matplotlib ships), and saved at :data:`DPI`
without the ``Software`` PNG chunk. Same inputs, same bytes.

The figures draw the decimated traces of :mod:`redqp.report.plotdata`. Every method has a fixed
colour, dash pattern and marker (:func:`method_style`), so methods whose curves coincide stay
distinguishable; the ``difference`` figure shows, on a log scale, how far each method's joint
angles are from the pseudoinverse's at the same α. Angles are in degrees throughout.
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
from PIL import Image

from redqp.config.schema import METHODS, OuterConfig, RunConfig
from redqp.report.plotdata import RunSummary
from redqp.simulation.trace import Trace
from redqp.status import RunStatus

FloatArray = NDArray[np.float64]

DPI = 150
#: Arm poses drawn per panel of the stroboscopic figure.
STROBE_POSES = 9
#: The method every other is compared with in the difference figure.
REFERENCE_METHOD = "pseudoinverse"
#: Differences below this [deg] are drawn at it (the log scale needs a floor).
DIFFERENCE_FLOOR_DEG = 1e-9
# Okabe–Ito colours (distinguishable with the common colour-vision deficiencies), one per method.
_PALETTE = ("#000000", "#56B4E9", "#D55E00", "#009E73", "#CC79A7", "#0072B2", "#E69F00", "#F0E442")
_DASHES: tuple[tuple[float, ...], ...] = ((), (6, 2), (1.5, 1.5), (7, 2, 1.5, 2), (3, 1.5), (9, 3), (1, 3))
_MARKERS = ("o", "s", "^", "D", "v", "P", "X")
_LIMIT_COLOR = "#d62728"


def _method_index(method: str) -> int:
    return METHODS.index(method) if method in METHODS else len(METHODS) + sum(map(ord, method))


def method_color(method: str) -> str:
    """A fixed colour per method, the same in every figure."""
    return _PALETTE[_method_index(method) % len(_PALETTE)]


def method_style(method: str) -> dict[str, Any]:
    """Colour, dash pattern and marker of ``method``: keyword arguments of :meth:`Axes.plot`.

    Markers are placed every tenth of the line, each method shifted, so that coinciding curves
    still show every method's markers.
    """
    k = _method_index(method)
    return {
        "color": method_color(method),
        "dashes": _DASHES[k % len(_DASHES)],
        "marker": _MARKERS[k % len(_MARKERS)],
        "markevery": (0.013 * (k % len(_MARKERS)), 0.1),
        "markersize": 4,
        "markerfacecolor": "none",
        "lw": 1.1,
    }


@dataclass
class RunView:
    """One run as the report sees it: its row of ``results.csv`` and its plot data (if any).

    ``row`` is the CSV text of its row, ``values`` the same row typed by
    :func:`redqp.results.table.read_table`; ``trace`` is the decimated trace of
    :mod:`redqp.report.plotdata` (tracking rows only), ``summary`` what the tables take from the
    full trace.
    """

    name: str
    experiment: str
    method: str
    alpha: float
    row: dict[str, str]
    trace: Trace | None = None
    config: RunConfig | None = field(default=None, repr=False)
    summary: RunSummary | None = None
    values: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def status(self) -> RunStatus:
        """The primary status (from the typed table)."""
        return RunStatus(self.values.get("status", RunStatus.OK))

    @property
    def flags(self) -> frozenset[RunStatus]:
        """Every status that applies (empty for ``ok``)."""
        return frozenset(self.values.get("flags", frozenset()))

    @property
    def detail(self) -> str:
        """What happened, when not ``ok`` (empty otherwise)."""
        return str(self.values.get("detail", ""))

    @property
    def label(self) -> str:
        return f"{self.method}, α = {self.alpha:g}"


def _time(trace: Trace) -> FloatArray:
    return np.asarray(trace["t"], dtype=float) - trace.tracking_start


def new_figure(width: float, height: float) -> Figure:
    """An empty figure of ``width`` × ``height`` inches on its own Agg canvas (constrained layout)."""
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


#: Colours of the PNG palette: the figures use a few line colours and their anti-aliased edges.
PNG_COLORS = 40


def png_bytes(fig: Figure) -> bytes:
    """``fig`` as an indexed-colour PNG at :data:`DPI`, no metadata chunk: equal figures give equal bytes.

    The RGBA drawing is reduced to a :data:`PNG_COLORS`-colour palette, octree without dithering
    (it keeps the greys apart from the line colours, which median cut merges at this size): about
    a quarter of the size of the full-colour file.
    """
    canvas = fig.canvas
    assert isinstance(canvas, FigureCanvasAgg)
    fig.set_dpi(DPI)
    canvas.draw()
    image = Image.fromarray(np.asarray(canvas.buffer_rgba())).convert("RGB")
    indexed = image.quantize(colors=PNG_COLORS, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
    buffer = io.BytesIO()
    indexed.save(buffer, format="png", optimize=True, dpi=(DPI, DPI))
    return buffer.getvalue()


def style() -> Any:
    """The style every figure is drawn under (matplotlib's defaults, a few sizes changed)."""
    rc: Any = dict(mpl.rcParamsDefault)  # matplotlib types rc keys as literals
    rc["backend"] = "agg"
    rc.update(
        {
            "font.family": "DejaVu Sans",
            "font.size": 9,
            "axes.titlesize": 9,
            "legend.fontsize": 7,
            "axes.grid": True,
            "grid.alpha": 0.3,
        }
    )
    return mpl.rc_context(rc=rc)


def _legend(ax: Axes, outside: bool = False) -> None:
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return
    unique = dict(zip(labels, handles, strict=True))
    if outside:  # many runs: keep the curves clear
        ax.legend(unique.values(), unique.keys(), loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    else:
        ax.legend(unique.values(), unique.keys(), loc="best", frameon=False, ncols=2 if len(unique) > 6 else 1)


def _by_alpha(runs: Sequence[RunView]) -> list[tuple[float, list[RunView]]]:
    alphas = list(dict.fromkeys(r.alpha for r in runs))
    return [(a, [r for r in runs if r.alpha == a and r.trace is not None]) for a in alphas]


def _row_of_panels(runs: Sequence[RunView], rows: int, height: float) -> tuple[Figure, NDArray[Any], list[Any]]:
    groups = _by_alpha(runs)
    fig = new_figure(2.9 * len(groups) + 1.5, height * rows + 0.5)
    axes = np.asarray(fig.subplots(rows, len(groups), sharex=True, squeeze=False))
    return fig, axes, groups


def error_figure(runs: Sequence[RunView], transient: float) -> Figure:
    """Task error norm [m] against tracking time, log scale, one panel per α, transient shaded."""
    fig, axes, groups = _row_of_panels(runs, 1, 3.0)
    for col, (alpha, group) in enumerate(groups):
        ax = axes[0, col]
        steady_min = []
        for r in group:
            assert r.trace is not None
            t = _time(r.trace)
            e = np.asarray(r.trace["error_norm"], dtype=float)
            steady = e[(t >= transient) & (e > 0)]
            if steady.size:
                steady_min.append(float(steady.min()))
            ax.plot(t, e, label=r.method, **method_style(r.method))
        ax.set_yscale("log")
        if steady_min:  # the first samples start near 0 (log scale): show from below the steady errors
            ax.set_ylim(bottom=0.2 * min(steady_min))
        ax.axvspan(0.0, transient, color="0.5", alpha=0.12, lw=0, label="transient (not in metrics)")
        ax.set_xlabel("tracking time [s]")
        ax.set_title(f"α = {alpha:g}")
        if col == 0:
            ax.set_ylabel("task error norm ‖x̃‖ [m]")
    _legend(axes[0, -1], outside=True)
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
    fig, axes, groups = _row_of_panels(paired, 1, 2.6)
    for col, (alpha, group) in enumerate(groups):
        ax = axes[0, col]
        for r in group:
            assert r.trace is not None
            d = np.degrees(np.asarray(r.trace["q_diff"], dtype=float))
            ax.plot(_time(r.trace), np.maximum(d, DIFFERENCE_FLOOR_DEG), label=r.method, **method_style(r.method))
        ax.set_yscale("log")
        ax.set_ylim(bottom=0.5 * DIFFERENCE_FLOOR_DEG)
        ax.set_xlabel("tracking time [s]")
        ax.set_title(f"α = {alpha:g}")
        if col == 0:
            ax.set_ylabel("‖q − q_pinv‖ [deg]")
    _legend(axes[0, -1], outside=True)
    return fig


def cost_figure(runs: Sequence[RunView], cost: str, unit: str) -> Figure:
    """Secondary cost against tracking time, one panel per α; log scale when positive and spanning > 20×."""
    fig, axes, groups = _row_of_panels(runs, 1, 2.8)
    for col, (alpha, group) in enumerate(groups):
        ax = axes[0, col]
        values = []
        for r in group:
            assert r.trace is not None
            c = np.asarray(r.trace["cost"], dtype=float)
            values.append(c[np.isfinite(c)])
            ax.plot(_time(r.trace), c, label=r.method, **method_style(r.method))
        every = np.concatenate(values) if values else np.array([])
        if every.size and np.all(every > 0) and every.max() / every.min() > 20:
            ax.set_yscale("log")
        ax.set_xlabel("tracking time [s]")
        ax.set_title(f"α = {alpha:g}")
        if col == 0:
            ax.set_ylabel(f"{cost} H(q)" + (f" [{unit}]" if unit else ""))
    _legend(axes[0, -1], outside=True)
    return fig


def _joint_grid(runs: Sequence[RunView]) -> tuple[Figure, NDArray[Any], list[tuple[float, list[RunView]]], list[str]]:
    groups = _by_alpha(runs)
    first = next(r.trace for _, g in groups for r in g if r.trace is not None)
    assert first is not None
    names = list(first.meta.get("joint_names") or [f"q{i + 1}" for i in range(first["q"].shape[1])])
    fig, axes, _ = _row_of_panels(runs, len(names), 1.6)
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
                q = np.degrees(np.asarray(r.trace["q"][:, j], dtype=float))
                lo, hi = min(lo, float(q.min())), max(hi, float(q.max()))
                ax.plot(_time(r.trace), q, label=r.method, **method_style(r.method))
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
    _legend(axes[0, -1], outside=True)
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
                tau = np.asarray(r.trace["tau_applied"][:, j], dtype=float)
                peak = max(peak, float(np.max(np.abs(tau))) if tau.size else 0.0)
                ax.plot(_time(r.trace), tau, label=r.method, **method_style(r.method))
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
    _legend(axes[0, -1], outside=True)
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


def strobe_times(runs: Sequence[RunView]) -> FloatArray:
    """The :data:`STROBE_POSES` tracking times [s] the stroboscopic figure draws.

    For a periodic reference (a circle of period T) shorter than the tracking they are spread over
    the last full period, ``t_end − T + k T / N``, k = 0 … N − 1 (N = :data:`STROBE_POSES`):
    distinct points of the path, in the posture the method has settled on. Otherwise they are
    ``k t_end / N``: spread evenly over the tracking, the end left out (on a closed path of one
    period it coincides with the start).
    """
    usable = [r for r in runs if r.trace is not None and len(r.trace["t"])]
    if not usable:
        return np.zeros(0)
    end = min(float(_time(r.trace)[-1]) for r in usable)  # type: ignore[arg-type]
    config = next((r.config for r in usable if r.config is not None), None)
    period = getattr(config.trajectory, "period", None) if config is not None else None
    if isinstance(period, float) and 0 < period <= end:
        return end - period + period * np.arange(STROBE_POSES) / STROBE_POSES
    return end * np.arange(STROBE_POSES) / STROBE_POSES


def strobe_figure(runs: Sequence[RunView]) -> Figure | None:
    """The arm at :func:`strobe_times`, one panel per method (rows) and α (columns).

    Under each arm: the reference path (thick, light grey) and the measured end-effector path
    (thin, the method's colour) over the whole tracking. Returns ``None`` when no run of the
    experiment has both plot data and a config to rebuild the arm from.
    """
    usable = [r for r in runs if r.trace is not None and r.config is not None]
    if not usable:
        return None
    methods = list(dict.fromkeys(r.method for r in usable))
    alphas = list(dict.fromkeys(r.alpha for r in usable))
    robot = _robot_of(usable[0].config)  # type: ignore[arg-type]
    times = strobe_times(usable)
    poses: dict[str, list[FloatArray]] = {}
    for r in usable:
        assert r.trace is not None
        assert r.config is not None
        arm = robot if r.config.robot == usable[0].config.robot else _robot_of(r.config)  # type: ignore[union-attr]
        t = _time(r.trace)
        q = np.asarray(r.trace["q"], dtype=float)
        picks: list[int] = np.searchsorted(t, times - 1e-9).clip(0, max(len(t) - 1, 0)).tolist() if len(t) else []
        poses[r.name] = [arm_points(arm, q[k]) for k in picks]
    every = np.vstack([p for ps in poses.values() for p in ps])
    basis, labels = _projection(robot, every)
    flat = every @ basis
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    pad = 0.06 * float(np.max(hi - lo))
    aspect = float((hi[1] - lo[1] + 2 * pad) / (hi[0] - lo[0] + 2 * pad))
    panel = 1.8
    fig = new_figure(panel * len(alphas) + 0.6, (panel * min(max(aspect, 0.3), 2.0) + 0.45) * len(methods) + 0.3)
    axes = np.asarray(fig.subplots(len(methods), len(alphas), squeeze=False, sharex=True, sharey=True))
    for r in usable:
        ax = axes[methods.index(r.method), alphas.index(r.alpha)]
        assert r.trace is not None
        for key, colour, width in (("x_d", "0.8", 3.2), ("x", method_color(r.method), 0.9)):
            path = np.asarray(r.trace[key], dtype=float)
            if path.size:
                flat2 = path[:, :2] if path.shape[1] == 2 else path[:, :3] @ basis
                ax.plot(flat2[:, 0], flat2[:, 1], color=colour, lw=width, solid_capstyle="round")
        count = len(poses[r.name])
        rgb = np.array(mpl.colors.to_rgb(method_color(r.method)))
        for k, pts in enumerate(poses[r.name]):
            p2 = pts @ basis
            light = 0.75 * (1 - k / max(count - 1, 1))  # opaque shades, light to dark (no alpha blending)
            shade = tuple(rgb + light * (1 - rgb))
            ax.plot(p2[:, 0], p2[:, 1], "-o", color=shade, lw=1.2, ms=2.2)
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
