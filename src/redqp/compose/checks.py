r"""Checks that know control: settings a config accepts but that cannot work as intended.

Each check is a pure function of a built run (:class:`~redqp.compose.build.RunSetup`) returning
:class:`Finding` s, each with the key path it is about. ``redqp validate`` and ``redqp run``
print them as warnings; with ``--strict`` a finding of level ``"refuse"`` stops the command. A
trace that would not fit in :data:`TRACE_MEMORY_BUDGET` is refused always (see
:func:`check_budget`).

**Gains.** The outer loop is, per task coordinate, the discrete integrator
``x̃_{k+1} = (1 − K T) x̃_k`` (and the inner loop the same in ``ṽ`` with ``K_v``): stable for
``0 < K T < 2``, monotone for ``K T < 1``, oscillating for ``1 < K T < 2``. The continuous-time
analysis behind the gains (the paper's) holds only for ``K T ≪ 1``; from ``K T ≥ 0.5`` the
sampled loop is already poorly damped (the closed loop with the plant's own lag oscillates), so
that is a warning; ``K T ≥ 1`` is refused under ``--strict``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import mujoco
import numpy as np

from redqp.collision.audit import length_text, robot_contacts
from redqp.collision.pairs import chain_bodies
from redqp.simulation.trace import Trace

if TYPE_CHECKING:
    from redqp.compose.build import RunSetup
    from redqp.config.schema import RunConfig
    from redqp.robots.model import RobotModel

#: K·T from which a loop gain is reported as poorly damped (warning only).
GAIN_WARN = 0.5
#: K·T from which a loop gain is refused under ``--strict`` (the sampled loop oscillates; unstable at 2).
GAIN_REFUSE = 1.0
#: Wall-clock cost of one control step [s], for estimates: ~40 µs measured for the paper's arm
#: under the pseudoinverse (``redqp run src/redqp/experiments/paper_joint_limits.yaml``), up to ~100 µs for mink.
STEP_COST_S = 50e-6
#: Largest trace kept in memory [bytes]. The trace is preallocated for the whole run and
#: compressed when saved (a second copy per field); 2 GiB leaves room for two jobs on an 8 GiB
#: machine. Longer runs record every N-th step with ``trace.every``.
TRACE_MEMORY_BUDGET = 2 * 1024**3
#: Estimated wall time [s] of one run above which it is reported (with the estimate).
LONG_RUN_S = 600.0
#: Trajectory samples checked against the arm's reach.
WORKSPACE_SAMPLES = 200
#: Slack on the reach bounds [m] (a reference exactly on the boundary is still reachable).
REACH_TOLERANCE = 1e-9
#: Distance of the tool at q0 from the path's start x_d(0) above which the start is reported [m]:
#: ten times the 1 mm tracking tolerance, far above the IK's residual (nanometres), below any offset
#: one would start tracking from on purpose.
START_DISTANCE = 0.01
#: Angle of the tool's orientation at q0 from the path's at t = 0 above which a pose task's start
#: is reported [rad] (1°).
START_ANGLE = math.radians(1.0)

Level = Literal["warn", "refuse"]


@dataclass(frozen=True)
class Finding:
    """One problem of a run config: the key path it is about, what is wrong, and how bad it is."""

    key: str
    message: str
    level: Level = "refuse"


def check_gains(setup: RunSetup) -> list[Finding]:
    """``K T`` and ``K_v T`` against :data:`GAIN_WARN` and :data:`GAIN_REFUSE` (see the module docstring)."""
    period = setup.config.control_period
    gains = {"outer.K": getattr(setup.resolver, "gain", None), "inner.kv": setup.inner.kv}
    out: list[Finding] = []
    for key, gain in gains.items():
        if gain is None:
            continue
        kt = float(np.max(gain)) * period
        symbol = "K·T" if key == "outer.K" else "Kv·T"
        if kt >= GAIN_REFUSE:
            out.append(
                Finding(
                    key,
                    f"{symbol} = {kt:.3g} >= {GAIN_REFUSE:g}: the sampled loop oscillates (unstable for "
                    f"{symbol} >= 2); allowed: {symbol} < {GAIN_REFUSE:g} (lower the gain or control_period)",
                )
            )
        elif kt >= GAIN_WARN:
            out.append(
                Finding(
                    key,
                    f"{symbol} = {kt:.3g} >= {GAIN_WARN:g}: the sampled loop is poorly damped "
                    f"(oscillating above 1, unstable at 2)",
                    "warn",
                )
            )
    return out


def reach(robot: RobotModel, q: np.ndarray) -> tuple[np.ndarray, float, float, bool]:
    """The arm's reach in task coordinates: centre, inner and outer radius, and whether exact.

    The link lengths ``l_i`` are the distances between consecutive joint anchors and from the
    last anchor to the site (invariant under the joints' rotations). A planar task of a chain
    whose axes are all normal to the task plane reaches exactly the annulus
    ``max(0, 2 max l − Σ l) ≤ r ≤ Σ l`` around the first joint (joint ranges aside); otherwise
    ``Σ l`` around the first joint is an upper bound and the inner radius is 0.

    Args:
        robot: The arm.
        q: Any configuration [rad] (the lengths do not depend on it).
    """
    model = robot.mj_model
    data = mujoco.MjData(model)
    data.qpos[robot.qpos_adr] = q
    mujoco.mj_kinematics(model, data)
    ids = [int(i) for i in robot.joint_ids]
    site = data.site_xpos[robot.site_id].copy()
    points = [data.xanchor[i].copy() for i in ids] + [site]
    lengths = np.array([np.linalg.norm(b - a) for a, b in itertools.pairwise(points)])
    dims = 2 if robot.task.coord_dim == 2 else 3
    identity = np.eye(3)

    def task_point(p: np.ndarray) -> np.ndarray:
        return np.asarray(robot.task.coordinates(p, identity)[:dims])

    centre = task_point(points[0])
    planar = False
    rows = getattr(robot.task, "rows", None)  # a planar task: the two world axes of its plane
    if dims == 2 and rows is not None:
        normal = np.zeros(3)
        normal[3 - int(np.sum(rows))] = 1.0  # the third axis (rows are two of 0, 1, 2)
        axes = np.array([data.xaxis[i] for i in ids])
        planar = bool(np.all(np.abs(np.abs(axes @ normal) - 1.0) < 1e-9))
    total = float(lengths.sum())
    inner = max(0.0, 2.0 * float(lengths.max()) - total) if planar else 0.0
    return centre, inner, total, planar


def check_workspace(setup: RunSetup) -> list[Finding]:
    """Sampled points of the reference against :func:`reach` (one finding: the first point outside)."""
    config = setup.config
    centre, inner, outer, exact = reach(setup.robot, setup.q0)
    dims = len(centre)
    horizon = config.duration
    for t in np.linspace(0.0, horizon, WORKSPACE_SAMPLES):
        x_d = setup.trajectory.sample(float(t)).x_d[:dims]
        r = float(np.linalg.norm(x_d - centre))
        if r > outer + REACH_TOLERANCE or r < inner - REACH_TOLERANCE:
            shape = f"the annulus {inner:.3g} m <= r <= {outer:.3g} m" if exact else f"r <= {outer:.3g} m"
            where = "around the first joint" + ("" if exact else " (the sum of the link lengths)")
            return [
                Finding(
                    "trajectory",
                    f"the reference leaves the reachable workspace: at t = {t:.3g} s it is {r:.3g} m from "
                    f"the first joint, outside {shape} {where}",
                )
            ]
    return []


def _start_key(config: RunConfig) -> str:
    """The key that sets the start: ``initial.q_deg``, ``initial.keyframe`` or ``initial.ik``."""
    initial = config.initial
    return "initial.q_deg" if initial.q_deg is not None else "initial.keyframe" if initial.keyframe else "initial.ik"


def check_start(setup: RunSetup) -> list[Finding]:
    """The initial configuration (and the approach's start) inside the joint ranges."""
    robot = setup.robot
    out = []
    for where, q in start_states(setup):
        outside = [i for i in range(robot.n) if not robot.lower[i] <= q[i] <= robot.upper[i]]
        if outside:
            i = outside[0]
            out.append(
                Finding(
                    where,
                    f"joint {robot.joint_names[i]!r} starts at {np.degrees(q[i]):.4g} deg, outside its range "
                    f"[{np.degrees(robot.lower[i]):.4g}, {np.degrees(robot.upper[i]):.4g}] deg",
                )
            )
    return out


def start_states(setup: RunSetup) -> list[tuple[str, np.ndarray]]:
    """Where the plant starts (the approach's start when there is one) and where tracking starts, by key path."""
    starts = [(_start_key(setup.config), setup.q0)]
    if setup.approach is not None:
        starts.append(("approach.start_deg", np.asarray(setup.approach.start, dtype=float)))
    return starts


def check_contacts(setup: RunSetup) -> list[Finding]:
    """Contacts of the robot on the plant at the start, naming the two bodies and the depth.

    The plant simulates every contact of the file (a stock URDF's base and first link often
    overlap), and a parent–child pair is one no collision constraint watches; each pair in
    contact is a warning with the fix, ``plant.exclude_contacts``. (An obstacle of the scene
    overlapping the robot is an error of :func:`redqp.compose.build.build`.)
    """
    plant = setup.plant
    model = plant.model
    data = mujoco.MjData(model)
    chain = chain_bodies(model, plant.robot.joint_ids)
    scene = {o.name for o in setup.config.scene.obstacles}
    out = []
    for where, q in start_states(setup):
        data.qpos[plant.robot.qpos_adr] = q
        if plant.scene is not None:
            plant.scene.place(data, 0.0)
        mujoco.mj_forward(model, data)
        for touch in robot_contacts(model, data, chain):
            if touch.body1 in scene or touch.body2 in scene:
                continue
            why = (
                "an adjacent pair that no collision constraint watches"
                if touch.adjacent
                else "the run starts in contact"
            )
            out.append(
                Finding(
                    "plant.exclude_contacts",
                    f"at the start ({where}) bodies {touch.body1!r} and {touch.body2!r} overlap by "
                    f"{length_text(touch.depth)} ({touch.contacts} contacts), which the plant simulates ({why}); "
                    f"if the model means them to overlap: plant.exclude_contacts: "
                    f"[[{touch.body1}, {touch.body2}]]",
                    "warn",
                )
            )
    return out


def check_watched(setup: RunSetup) -> list[Finding]:
    """An audited run whose audit watches no pair: no geom of the robot can touch an obstacle.

    (Every candidate pair was filtered out, usually by ``contype``/``conaffinity``: visual-only
    link geoms.) The contacts are still audited, but ``min_distance`` stays NaN.
    """
    audit = setup.plant.audit
    if audit is None or audit.pairs:
        return []
    return [
        Finding(
            "scene.obstacles" if setup.config.scene.obstacles else "outer.limits",
            "no geom pair is watched: no geom of the robot can touch an obstacle (their contype/conaffinity "
            "bits never match, or the pairs are excluded), so min_distance stays nan",
            "warn",
        )
    ]


def check_path_start(setup: RunSetup) -> list[Finding]:
    """The tool at ``q0`` against the path's start ``x_d(0)`` (a warning above :data:`START_DISTANCE`).

    The distance is ``‖p_d(0) − p(q0)‖`` [m] of the task's position rows; for a pose task also the
    angle ``‖ω‖`` [rad] of the rotation from the tool's orientation to the path's, warned about
    above :data:`START_ANGLE`. A start off the path makes tracking begin with a jump of that size,
    which the error after the transient no longer shows.
    """
    robot = setup.robot
    task = robot.task
    norms = task.error_norms(task.error(setup.trajectory.sample(0.0).x_d, robot.position(setup.q0)))
    distance, angle = float(norms[0]), float(norms[1])
    parts = []
    if distance > START_DISTANCE:
        parts.append(f"{distance:.3g} m from the path's start x_d(0) (more than {START_DISTANCE:g} m)")
    if math.isfinite(angle) and angle > START_ANGLE:
        parts.append(
            f"{math.degrees(angle):.3g} deg from its orientation (more than {math.degrees(START_ANGLE):g} deg)"
        )
    if not parts:
        return []
    initial = setup.config.initial
    seed = f"seed_keyframe: {initial.keyframe}" if initial.keyframe else "seed_deg: [...]"
    return [
        Finding(
            _start_key(setup.config),
            f"the tool starts {' and '.join(parts)}, so tracking begins with a jump; start on the path "
            f"with initial: {{ik: {{{seed}}}}}, or move the path to the tool",
            "warn",
        )
    ]


def check_torques(setup: RunSetup) -> list[Finding]:
    """Joints whose torque input is unbounded while the plant saturates (a warning naming ``plant.torque_limits``).

    A file whose servos have no ``forcerange`` (and whose joints no ``actuatorfrcrange``) gives
    the plant inputs without bound (:mod:`redqp.robots.drive`): it never saturates, so a run
    asking torques no motor delivers still ends ``ok``.
    """
    plant = setup.plant
    if not setup.config.plant.saturate:
        return []
    unbounded = [drive.joint for drive in plant.drive if not math.isfinite(drive.limit)]
    if not unbounded:
        return []
    names = ", ".join(repr(name) for name in unbounded)
    which = f"all {len(unbounded)} joints" if len(unbounded) == len(plant.drive) else f"joints {names}"
    return [
        Finding(
            "plant.torque_limits",
            f"the torque inputs of {which} are unbounded (the file gives no forcerange or actuatorfrcrange), "
            f"so the plant never saturates; bound them with plant.torque_limits: [{len(plant.drive)} numbers, "
            "N m, one per joint]",
            "warn",
        )
    ]


def control_steps(config: RunConfig) -> int:
    """Control steps a run of ``config`` simulates to its end (approach included)."""
    approach = config.approach.duration if config.approach.enabled else 0.0
    return round(approach / config.control_period) + round(config.duration / config.control_period)


def steps(setup: RunSetup) -> int:
    """Control steps of the run (approach included)."""
    return control_steps(setup.config)


def estimate(setup: RunSetup) -> tuple[float, int]:
    """Estimated wall time [s] (``steps × STEP_COST_S``) and trace size in memory [bytes]."""
    robot = setup.robot
    rows = -(-steps(setup) // setup.config.trace.every)
    return steps(setup) * STEP_COST_S, rows * Trace.row_bytes(robot.n, robot.m, robot.task.coord_dim)


def check_budget(setup: RunSetup) -> list[Finding]:
    """A trace over :data:`TRACE_MEMORY_BUDGET` (refused), and a run longer than :data:`LONG_RUN_S`.

    The refusal names the ``trace.every`` that fits; the long run is a warning with its estimate.
    """
    wall, size = estimate(setup)
    out = []
    if wall > LONG_RUN_S:
        out.append(
            Finding(
                "duration",
                f"about {wall / 60:.3g} min of wall time ({steps(setup)} control steps at ~{STEP_COST_S * 1e6:g} µs)",
                "warn",
            )
        )
    if size <= TRACE_MEMORY_BUDGET:
        return out
    every = setup.config.trace.every * -(-size // TRACE_MEMORY_BUDGET)
    return [
        *out,
        Finding(
            "trace.every",
            f"the trace would take {size / 1024**3:.3g} GiB in memory, over the budget of "
            f"{TRACE_MEMORY_BUDGET / 1024**3:g} GiB; allowed: a shorter duration or trace.every >= {every}",
        ),
    ]


def check_run(setup: RunSetup) -> list[Finding]:
    """Every finding of the checks of a built run, in this order.

    :func:`check_gains`, :func:`check_workspace`, :func:`check_start`, :func:`check_contacts`,
    :func:`check_watched`, :func:`check_path_start`, :func:`check_torques`.
    """
    return [
        *check_gains(setup),
        *check_workspace(setup),
        *check_start(setup),
        *check_contacts(setup),
        *check_watched(setup),
        *check_path_start(setup),
        *check_torques(setup),
    ]
