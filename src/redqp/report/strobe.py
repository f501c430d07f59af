"""The stroboscopic figure: the arm drawn at a few instants of tracking, with its end-effector path.

The arm is rebuilt from each run's config (kept in its plot data) and its joint axes and
end-effector site placed by MuJoCo's forward kinematics at the decimated joint angles; a planar
arm is drawn in its task plane, any other in the principal plane of the points drawn. Lengths in
metres.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import matplotlib as mpl
import mujoco
import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from redqp.config.build import rebuild_robot
from redqp.report.canvas import method_color, new_figure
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


__all__ = ["STROBE_POSES", "arm_points", "strobe_figure", "strobe_times"]
