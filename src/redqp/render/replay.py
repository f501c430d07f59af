"""A recorded run made ready to replay: its arm rebuilt from its config, its trace as functions of time.

A run's trace (``DIR/traces/<run>.npz``) records the measured joint angles ``q(t)`` [rad] and the
reference ``x_d(t)`` at the control steps it kept; its metadata holds the run's config, from which
the arm (with its tool frame and whatever else the run's model holds) is rebuilt
(:func:`redqp.compose.build.rebuild_robot`). Between two samples the joint angles are interpolated
linearly; the reference and the tool's actual path are kept as 3-D polylines in the world frame
[m], decimated to at most :data:`MAX_PATH_POINTS` points.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from fnmatch import fnmatchcase
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray
from pydantic import ValidationError

from redqp.compose.build import rebuild_robot
from redqp.config.schema import RunConfig
from redqp.errors import RedqpError, ResultsError
from redqp.results.store import ResultsStore
from redqp.results.traces import load_trace
from redqp.robots.model import RobotModel
from redqp.robots.taskspace import PlanarPosition, Pose
from redqp.simulation.trace import Trace

FloatArray = NDArray[np.float64]

#: Points of the reference and of the tool's path kept for drawing (evenly spaced samples).
MAX_PATH_POINTS = 240


def _alpha_text(alpha: float) -> str:
    return f"{alpha:g}".replace("-", "−")


@dataclass
class Replay:
    """One run to replay.

    Attributes:
        name: The run's name (``results.csv``'s ``run``).
        experiment: Its experiment.
        method: Its outer-loop method.
        alpha: Its gradient-projection gain α.
        robot: The arm rebuilt from the run's config; ``robot.mj_model`` is what is drawn.
        t: Sample times of the trace [s] (from the start of the simulation, approach included).
        q: Measured joint angles at ``t`` [rad], shape (k, n).
        path_t: Times of the path points [s], shape (p,).
        reference: The reference position at ``path_t`` [m], world frame, shape (p, 3).
        tool: The tool's position at ``path_t`` [m], shape (p, 3).
        reference_quat: The reference orientation [w, x, y, z] at ``path_t`` (pose tasks), else ``None``.
    """

    name: str
    experiment: str
    method: str
    alpha: float
    robot: RobotModel
    t: FloatArray
    q: FloatArray
    path_t: FloatArray
    reference: FloatArray
    tool: FloatArray
    reference_quat: FloatArray | None

    def label(self, experiment: bool = False) -> str:
        """``method, α = value`` (after ``experiment:`` when asked): the text written on the run's tile."""
        text = f"{self.method}, α = {_alpha_text(self.alpha)}"
        return f"{self.experiment}: {text}" if experiment else text

    def arm_key(self) -> tuple[str, bytes]:
        """Equal for runs of the same arm (its name and body placement): they share the default camera."""
        model = self.robot.mj_model
        return self.robot.name, model.body_pos.tobytes() + model.geom_size.tobytes()

    @property
    def start(self) -> float:
        return float(self.t[0])

    @property
    def end(self) -> float:
        return float(self.t[-1])

    def q_at(self, time: float) -> FloatArray:
        """Joint angles [rad] at ``time`` [s]: linear between samples, held beyond the ends."""
        return np.array([np.interp(time, self.t, self.q[:, j]) for j in range(self.q.shape[1])])

    def pose(self, data: mujoco.MjData, time: float) -> None:
        """Put the arm of ``data`` (an ``MjData`` of ``robot.mj_model``) at ``time`` and run its kinematics."""
        data.qpos[self.robot.qpos_adr] = self.q_at(time)
        mujoco.mj_fwdPosition(self.robot.mj_model, data)

    def reference_at(self, time: float) -> tuple[FloatArray, FloatArray | None]:
        """The reference position [m] and, for pose tasks, orientation quaternion at ``time`` [s]."""
        p = np.array([np.interp(time, self.path_t, self.reference[:, k]) for k in range(3)])
        if self.reference_quat is None:
            return p, None
        k = int(np.clip(np.searchsorted(self.path_t, time), 0, len(self.path_t) - 1))
        return p, self.reference_quat[k]


def _picks(count: int, limit: int) -> NDArray[np.intp]:
    """Indices of at most ``limit`` evenly spaced samples of ``count``, the first and the last included."""
    if count <= limit:
        return np.arange(count)
    return np.unique(np.round(np.linspace(0, count - 1, limit)).astype(np.intp))


def replay_of(name: str, experiment: str, method: str, alpha: float, trace: Trace) -> Replay:
    """A :class:`Replay` of ``trace``, its arm rebuilt from the config in the trace's metadata.

    Raises:
        ResultsError: The trace holds no config, or the config no longer builds (a moved arm file).
    """
    if "config" not in trace.meta:
        raise ResultsError(f"run {name!r}: its trace records no config to rebuild the arm from")
    try:
        robot = rebuild_robot(RunConfig.model_validate(trace.meta["config"]))
    except (ValidationError, RedqpError) as exc:
        first = str(exc).splitlines()[0]
        raise ResultsError(f"run {name!r}: its arm cannot be rebuilt from the recorded config: {first}") from None
    t = np.asarray(trace["t"], dtype=float)
    if len(t) == 0:
        raise ResultsError(f"run {name!r}: its trace is empty (the run stopped before its first step)")
    q = np.asarray(trace["q"], dtype=float)
    picks = _picks(len(t), MAX_PATH_POINTS)
    model = robot.mj_model
    data = mujoco.MjData(model)
    tool = np.empty((len(picks), 3))
    for i, k in enumerate(picks):
        data.qpos[robot.qpos_adr] = q[k]
        mujoco.mj_kinematics(model, data)
        tool[i] = data.site_xpos[robot.site_id]
    x_d = np.asarray(trace["x_d"], dtype=float)[picks]
    if isinstance(robot.task, PlanarPosition):  # the plane's two coordinates, the third the tool's own
        reference = tool.copy()
        reference[:, robot.task.rows] = x_d
    else:
        reference = x_d[:, :3].copy()
    quat = x_d[:, 3:7].copy() if isinstance(robot.task, Pose) else None
    return Replay(name, experiment, method, alpha, robot, t, q, t[picks], reference, tool, quat)


def load_replays(root: str | Path, patterns: Sequence[str]) -> list[Replay]:
    """The runs of a results folder named by ``patterns`` (run names or glob patterns), in that order.

    Each pattern contributes the runs of ``results.csv`` it matches, in the file's order; a run
    matched twice is replayed once.

    Raises:
        ResultsError: No ``results.csv``, a pattern that matches no run, or a matched run without a trace.
    """
    store = ResultsStore(root)
    if not store.results_csv.is_file():
        raise ResultsError(f"{store.root}: no results.csv; allowed: a folder written by `redqp run`")
    rows = store.read_rows()
    chosen: dict[str, dict[str, str]] = {}
    for pattern in patterns:
        matched = [row for row in rows if fnmatchcase(row["run"], pattern)]
        if not matched:
            example = rows[0]["run"] if rows else "(none)"
            raise ResultsError(
                f"{store.root}: --run {pattern!r} matches no run; allowed: a run name of results.csv "
                f"or a glob pattern, e.g. {example!r}"
            )
        chosen.update({row["run"]: row for row in matched if row["run"] not in chosen})
    return replays_of_rows(store, list(chosen.values()))


def replays_of_rows(store: ResultsStore, rows: Sequence[dict[str, str]]) -> list[Replay]:
    """The runs of ``rows`` (rows of the store's ``results.csv``), each from its trace.

    Raises:
        ResultsError: A run without a trace file, or whose arm cannot be rebuilt.
    """
    replays = []
    for row in rows:
        name = row["run"]
        path = store.root / row["trace"] if row.get("trace") else None
        if path is None or not path.is_file():
            config = store.read_metadata().get("config") or "COMPARISON.yaml"
            raise ResultsError(
                f"{store.root}: run {name!r} has no trace ({row.get('trace') or 'none recorded'}); traces are "
                f"written by `redqp run` and not committed: `redqp run {config} --out DIR` writes them, then "
                f"`redqp render DIR --run {name}`"
            )
        alpha = float(row["alpha"]) if row.get("alpha") else math.nan
        replays.append(replay_of(name, row["experiment"], row["method"], alpha, load_trace(path)))
    return replays


__all__ = ["MAX_PATH_POINTS", "Replay", "load_replays", "replay_of", "replays_of_rows"]
