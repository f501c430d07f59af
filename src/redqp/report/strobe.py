"""The stroboscopic figure: the arm drawn at a few instants of tracking, with its end-effector path.

The arm is rebuilt from each run's config (kept in its plot data) and its joint axes and
end-effector site placed by MuJoCo's forward kinematics at the decimated joint angles; a planar
arm is drawn in its task plane, any other in the principal plane of the points drawn, snapped to
two world axes when it lies near them (:func:`projection`); the figure's title names the plane.
Lengths in metres.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import matplotlib as mpl
import mujoco
import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from redqp.compose.build import rebuild_robot
from redqp.render.palette import method_color
from redqp.report.canvas import new_figure
from redqp.report.figures import tracking_time
from redqp.report.runs import RunView

FloatArray = NDArray[np.float64]

#: Arm poses drawn per panel of the stroboscopic figure.
STROBE_POSES = 9


def arm_points(robot: Any, q: FloatArray) -> FloatArray:
    """World positions of the joint axes and the end-effector site at ``q``, shape (n + 1, 3)."""
    data = mujoco.MjData(robot.mj_model)
    data.qpos[robot.qpos_adr] = q
    mujoco.mj_kinematics(robot.mj_model, data)
    anchors = data.xanchor[robot.joint_ids]
    return np.vstack([anchors, data.site_xpos[robot.site_id]])


#: A principal axis within this angle [deg] of a world axis is drawn as that axis.
SNAP_DEG = 10.0
_WORLD = "xyz"


@dataclass(frozen=True)
class Projection:
    """The plane the stroboscopic figure is drawn in.

    Attributes:
        basis: (3, 2) orthonormal columns: the world directions of the drawing's horizontal and
            vertical axes.
        names: The two axes' names: world axes (``"y"``, ``"z"``) or ``"u"``, ``"v"``.
        plane: The plane in words, for the figure's title, e.g. ``"y–z plane"`` or the principal
            plane with the world directions of ``u`` and ``v``.
    """

    basis: FloatArray
    names: tuple[str, str]
    plane: str

    @property
    def labels(self) -> tuple[str, str]:
        """The axis labels: ``"y [m]"``, ``"z [m]"``."""
        return (f"{self.names[0]} [m]", f"{self.names[1]} [m]")


def _world_axis(direction: FloatArray) -> int | None:
    """The world axis (0, 1, 2) within :data:`SNAP_DEG` of ``direction`` (a unit vector, either sign), else ``None``."""
    k = int(np.argmax(np.abs(direction)))
    return k if abs(float(direction[k])) >= np.cos(np.radians(SNAP_DEG)) else None


def _axes_plane(axes: tuple[int, int]) -> Projection:
    """The world axes ``axes`` (horizontal, vertical) as a :class:`Projection`."""
    basis = np.zeros((3, 2))
    basis[axes[0], 0] = basis[axes[1], 1] = 1.0
    names = (_WORLD[axes[0]], _WORLD[axes[1]])
    return Projection(basis, names, f"{names[0]}–{names[1]} plane")


def projection(points: FloatArray, plane: str | None = None) -> Projection:
    """The drawing plane: a planar task's own ``plane`` (e.g. ``"xy"``), else the principal plane of ``points``.

    The principal plane is spanned by the two leading right singular vectors of the centred points
    (n, 3), each signed so that its largest component is positive. When both lie within
    :data:`SNAP_DEG` of two world axes, the plane is those axes' (``"y–z plane"``), z vertical
    when it is one of them; otherwise its axes are ``u`` and ``v`` and the title states their
    world directions.
    """
    if plane is not None:
        return _axes_plane((_WORLD.index(plane[0]), _WORLD.index(plane[1])))
    centred = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    basis = vt[:2].T.copy()
    for k in range(2):  # a deterministic sign: the largest component positive
        if basis[np.argmax(np.abs(basis[:, k])), k] < 0:
            basis[:, k] *= -1
    first, second = _world_axis(basis[:, 0]), _world_axis(basis[:, 1])
    if first is not None and second is not None and first != second:
        return _axes_plane((second, first) if first == 2 else (first, second))

    def direction(k: int) -> str:
        return "(" + ", ".join(f"{v:.2f}" for v in np.round(basis[:, k], 2) + 0.0) + ")"  # no "-0.00"

    return Projection(basis, ("u", "v"), f"principal plane, in world x, y, z:\nu = {direction(0)}, v = {direction(1)}")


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
    end = min(float(tracking_time(r.trace)[-1]) for r in usable)  # type: ignore[arg-type]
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
    robot = rebuild_robot(usable[0].config)  # type: ignore[arg-type]
    times = strobe_times(usable)
    poses: dict[str, list[FloatArray]] = {}
    for r in usable:
        assert r.trace is not None
        assert r.config is not None
        arm = robot if r.config.robot == usable[0].config.robot else rebuild_robot(r.config)  # type: ignore[union-attr]
        t = tracking_time(r.trace)
        q = np.asarray(r.trace["q"], dtype=float)
        picks: list[int] = np.searchsorted(t, times - 1e-9).clip(0, max(len(t) - 1, 0)).tolist() if len(t) else []
        poses[r.name] = [arm_points(arm, q[k]) for k in picks]
    every = np.vstack([p for ps in poses.values() for p in ps])
    plane = getattr(robot.task, "plane", None)
    drawn = projection(every, plane if isinstance(plane, str) else None)
    basis, labels = drawn.basis, drawn.labels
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
    for j, alpha in enumerate(alphas):  # α over the columns, the method beside the rows: no title collides
        axes[0, j].set_title(f"α = {alpha:g}")
    for ax in axes[-1, :]:
        ax.set_xlabel(labels[0])
    for i, method in enumerate(methods):
        axes[i, 0].set_ylabel(f"{method}\n{labels[1]}")
    fig.suptitle(drawn.plane, fontsize=8)
    for i, m in enumerate(methods):
        for j, a in enumerate(alphas):
            if not any(r.method == m and r.alpha == a for r in usable):
                axes[i, j].set_visible(False)
    return fig


__all__ = ["SNAP_DEG", "STROBE_POSES", "Projection", "arm_points", "projection", "strobe_figure", "strobe_times"]
