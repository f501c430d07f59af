"""The batched engine: ``B`` runs of one robot, method and period, one control period at a time for all.

Each run keeps the components its config builds for the per-run engine (plant, controller model,
resolver, inner loop, trajectory, sensor, cost), and a :class:`~redqp.simulation.loop.ControlLoop`
of them checks and resets them as for a run of its own. What one period computes is
:meth:`ControlLoop.step`'s, for every simulation together: the plants are one
:class:`~redqp.batched.models.PlantBatch`, the controllers' models one
:class:`~redqp.batched.models.ControllerBatch`, the outer loop a
:class:`~redqp.batched.outer.BatchOuterLoop`, and the inner loop's eq. (11) is evaluated on the
``(B, n)`` arrays. A simulation that diverges or fails stops (its trace ends there, with the
per-run engine's status and detail) while the others go on.

Runs with obstacles or a collision limit are audited on their plants as the per-run engine
audits them (:class:`~redqp.batched.models.PlantBatch`: one ``mj_step`` at a time, each run's own
:class:`~redqp.collision.audit.CollisionAudit`), and their moving obstacles are placed on each
run's controller model every period, where its collision limit and ``obstacle_distance`` cost
read them. The QP with a collision limit stacks the limit's rows ``G v ≤ h`` of every simulation,
one per monitored pair (:class:`~redqp.batched.collision.BatchCollisionRows`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Sequence
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from redqp.batched.costs import BatchCosts
from redqp.batched.models import ControllerBatch, PlantBatch, same_forward
from redqp.batched.outer import BatchOuterLoop, BatchPseudoinverse
from redqp.batched.qp import BatchQP, stackable
from redqp.controllers.velocity import InnerLoop, ModelBasedVelocityController, computed_torque, tracking_acceleration
from redqp.costs.base import Cost
from redqp.errors import InputError
from redqp.resolvers.base import Resolver
from redqp.resolvers.pseudoinverse import DampedPseudoinverseResolver, PseudoinverseResolver
from redqp.robots.model import RobotModel, range_violation
from redqp.simulation.loop import (
    DIVERGENCE_SPEED,
    RECORDED,
    STEPPED,
    ApproachPhase,
    ControlLoop,
    StepFault,
    spectral_norms,
    step_count,
)
from redqp.simulation.plant import Plant
from redqp.simulation.runner import mujoco_warnings, trace_meta
from redqp.simulation.sensors import JointSensor
from redqp.simulation.tally import TALLIED, Tally
from redqp.simulation.trace import Trace, allocate_fields
from redqp.status import RunStatus
from redqp.trajectories.base import Trajectory

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int_]
BoolArray = NDArray[np.bool_]


class LoopParts(Protocol):
    """The components of one run (what :class:`redqp.config.build.RunSetup` holds)."""

    plant: Plant
    robot: RobotModel
    resolver: Resolver
    trajectory: Trajectory
    q0: FloatArray
    approach: ApproachPhase | None
    cost: Cost | None
    sensor: JointSensor

    @property
    def inner(self) -> InnerLoop:
        """The inner loop (eq. (11) for the batched engine)."""


def check_batchable(parts: Sequence[LoopParts]) -> None:
    """Refuse runs the batched engine cannot step together (the per-run engine runs them).

    Raises:
        InputError: An approach phase, an inner loop that is not eq. (11) on a MuJoCo model, or
            runs whose robots, tasks or methods differ.
    """
    first = parts[0]
    for p in parts:
        if p.approach is not None:
            raise InputError("the batched engine runs no approach phase; use the per-run engine")
        if not isinstance(p.inner, ModelBasedVelocityController) or not isinstance(p.inner.dynamics, RobotModel):
            raise InputError("the batched engine needs eq. (11) on a MuJoCo model (inner.model mujoco or perturbed)")
        same = (
            p.robot.n == first.robot.n
            and p.robot.task.describe() == first.robot.task.describe()
            and type(p.resolver) is type(first.resolver)
        )
        if not same:  # (the plants' dynamics, timestep included, are PlantBatch's to compare)
            raise InputError("the runs of a batch must share robot, task and method")


def batch_outer_loop(resolvers: Sequence[Resolver]) -> BatchOuterLoop:
    """The batched outer loop of these resolvers.

    Eq. (10) vectorised when all are pseudoinverse (damped or not), the stacked QP
    (:class:`~redqp.batched.qp.BatchQP`) when they are :func:`~redqp.batched.qp.stackable`, else each
    run's own resolver.
    """
    kinds = {type(r) for r in resolvers}
    if kinds in ({PseudoinverseResolver}, {DampedPseudoinverseResolver}):
        return BatchPseudoinverse(resolvers)  # type: ignore[arg-type]
    if stackable(resolvers):
        return BatchQP(resolvers)  # type: ignore[arg-type]
    return BatchOuterLoop(resolvers)


def simulate_batch(
    parts: Sequence[LoopParts],
    duration: float,
    control_period: float,
    *,
    transient: Sequence[float],
    every: int = 1,
    nthread: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[Trace]:
    """Run ``B`` closed loops in lockstep and return one :class:`Trace` per run, as :func:`~redqp.simulation.simulate`.

    Args:
        parts: The runs' components (see :func:`check_batchable`).
        duration: Tracking time [s].
        control_period: ``T`` [s], a whole multiple of the plants' timestep.
        transient: Each run's tracking time [s] the error statistics skip.
        every: Record every ``every``-th control step.
        nthread: Threads of MuJoCo's pool for the plants and the controllers' models.
        progress: Called as ``progress(step, total)`` every 100 steps.

    Raises:
        InputError: The runs cannot be stepped together, or a run's parts do not fit (as
            :class:`ControlLoop`).
    """
    if every < 1:
        raise InputError(f"trace decimation must be a whole number >= 1, got {every}")
    check_batchable(parts)
    engine = _Batched(parts, control_period, transient, nthread)
    total = step_count(duration, control_period, "duration")
    warnings: list[str] = []
    with mujoco_warnings(warnings):  # the counters name them per simulation (see _Batched.traces)
        engine.run(total, every, progress)
    return engine.traces(every)


class _Batched:
    """The state of a batched run: the batches, the per-simulation parameters, the records."""

    def __init__(
        self, parts: Sequence[LoopParts], control_period: float, transient: Sequence[float], nthread: int
    ) -> None:
        self.parts = parts
        self.loops = [
            ControlLoop(
                p.plant, p.robot, p.resolver, p.inner, p.trajectory, p.q0, control_period, None, p.cost, p.sensor
            )
            for p in parts
        ]
        self.nsim = nsim = len(parts)
        self.robot = robot = parts[0].robot
        self.control_period = control_period
        self.substeps = self.loops[0].substeps
        inners: list[ModelBasedVelocityController] = [p.inner for p in parts]  # type: ignore[misc]
        own = all(inner.dynamics is p.robot for inner, p in zip(inners, parts, strict=True))
        models: list[RobotModel] = [robot] * nsim if own else [inner.dynamics for inner in inners]  # type: ignore[misc]
        self.passive = np.array([inner.compensates_passive for inner in inners])
        self.sensors = [p.sensor for p in parts]
        self.ideal = np.array([s.ideal for s in self.sensors])
        shared = self._shared(parts[0].plant, robot, models)
        frames = ControllerBatch.fields_read(robot) if shared.any() else ()
        self.plants = PlantBatch([p.plant for p in parts], nthread, frames)
        self.controller = ControllerBatch(robot, models, nthread, self.plants.fields, shared)
        self.outer = batch_outer_loop([p.resolver for p in parts])
        if isinstance(self.outer, BatchQP):  # (the controllers' pass precedes every outer step)
            self.outer.read_kinematics(self.controller)
        self.kv = np.stack([inner.kv for inner in inners])
        self.implicit = np.stack([
            np.zeros(robot.n) if inner.implicit_damping is None else inner.implicit_damping for inner in inners
        ])  # fmt: skip
        self.q0 = np.stack([loop.q0 for loop in self.loops])
        self.costs = BatchCosts([p.cost for p in parts], [p.robot for p in parts])
        self.lower = np.stack([p.robot.lower for p in parts])
        self.upper = np.stack([p.robot.upper for p in parts])
        # one sample per distinct reference (runs that differ in α, gains or seeds share theirs)
        keys: dict[Hashable, int] = {}
        self.references: list[Trajectory] = []
        index = []
        for p in parts:
            key = p.trajectory.identity()  # equal type and parameters (or the same object)
            if key not in keys:
                keys[key] = len(self.references)
                self.references.append(p.trajectory)
            index.append(keys[key])
        self.reference_of = np.array(index)
        self.transient = np.asarray(transient, dtype=float)
        self.status = [RunStatus.OK] * nsim
        self.detail = [""] * nsim
        self.alive = np.ones(nsim, dtype=bool)
        #: Whether no simulation has stopped (stops are final).
        self.all_alive = True
        self.lengths = np.zeros(nsim, dtype=int)
        # the moving obstacles of each distinct controller model (ControlLoop.step places them)
        robots = {id(p.robot): p.robot for p in parts}.values()
        self.scenes = [(r.scene, r.data) for r in robots if r.scene is not None and r.scene.moving]

    def _shared(self, plant: Plant, robot: RobotModel, models: Sequence[RobotModel]) -> BoolArray:
        """The simulations whose controllers can read the plants' pass (see :class:`ControllerBatch`).

        Their sensor is ideal (the measured state is the plant's), their inner loop reads no
        passive torques, and their model gives the plant's frames, ``M`` and bias
        (:func:`~redqp.batched.models.same_forward`) on the same joints and site; and no plant is
        audited (an audit reads each step's start, the shared pass ends a period at its end).
        """
        if any(p.plant.audit is not None for p in self.parts):
            return np.zeros(len(models), dtype=bool)
        layout = (
            np.array_equal(plant.robot.qpos_adr, robot.qpos_adr)
            and np.array_equal(plant.robot.dof_adr, robot.dof_adr)
            and np.array_equal(plant.robot.joint_ids, robot.joint_ids)
            and plant.robot.site_id == robot.site_id
        )
        same: dict[int, bool] = {}
        for model in models:
            if layout and id(model.mj_model) not in same:
                same[id(model.mj_model)] = same_forward(plant.model, model.mj_model)
        return np.array([
            layout and bool(ideal) and not passive and same[id(model.mj_model)]
            for ideal, passive, model in zip(self.ideal, self.passive, models, strict=True)
        ])  # fmt: skip

    def _stop(self, sims: IntArray | list[int], fault: StepFault) -> None:
        """Stop the simulations ``sims`` for ``fault`` (their traces end at their last record)."""
        for i in np.asarray(sims, dtype=int).tolist():
            self.alive[i] = self.all_alive = False
            self.status[i], self.detail[i] = fault

    def run(self, total: int, every: int, progress: Callable[[int, int], None] | None) -> None:
        """Reset every loop and run ``total`` control periods."""
        robot, nsim, period, n = self.robot, self.nsim, self.control_period, self.robot.n
        for loop in self.loops:
            loop.reset(plant=False)  # (the plants are the batch's)
        self.plants.reset(self.q0)
        task, costs, alive = robot.task, self.costs, self.alive
        rows = -(-total // every)
        # (rows, B, …): a period's row of every simulation contiguous, each trace a (strided) view
        rec = self.rec = allocate_fields(nsim, robot.n, robot.m, task.coord_dim, (rows,))
        rec["t"][:] = (np.arange(rows) * every * period)[:, None]  # = k · T of each recorded period k
        self.tally = tally = Tally(nsim, 0.0, self.transient, task.has_orientation)
        # the tally counts the record's rows at the end when every period is recorded, else it buffers each period
        buffered = every > 1
        if buffered:
            tally.buffer(n, total)
        references = self.references
        x_d = np.empty((nsim, task.coord_dim))
        xd_dot = np.empty((nsim, robot.m))
        samples_x, samples_xd = np.empty((len(references), task.coord_dim)), np.empty((len(references), robot.m))
        previous = np.zeros((nsim, robot.n))
        lower, upper = self.lower, self.upper
        all_ideal, implicit = bool(self.ideal.all()), bool(self.implicit.any())
        compensated = self.controller.has_passive and bool(self.passive.any())
        unsaturated = np.zeros(nsim, dtype=bool)  # (applied is tau: every command stepped as it is, none clipped)
        everyone = np.arange(nsim)
        audited, scenes = self.plants.audited, self.scenes
        fields = [(name, rec[name]) for name in (*RECORDED[1:], *STEPPED)]  # (t is written above)
        r = -1
        for k in range(total):
            t = k * period
            state = self.plants.measure()
            q_true, qd_true = state[:, :n], state[:, n:]
            # |q_i|, |q̇_i| ≤ v_max proves the state finite and the speeds below v_max (the exact check runs otherwise)
            if not np.abs(state).max() <= DIVERGENCE_SPEED:
                self._check_state(t, q_true, qd_true)
                if not alive.any():
                    break
            all_alive = self.all_alive
            if not all_alive:  # the stopped simulations' rows: harmless stand-ins
                q_true[~alive], qd_true[~alive] = self.q0[~alive], 0.0
            q, qd = q_true, qd_true
            if not all_ideal:
                q, qd = q_true.copy(), qd_true.copy()
                for i in np.flatnonzero(alive & ~self.ideal):
                    q[i], qd[i] = self.sensors[i].measure(q_true[i], qd_true[i])
            if len(references) == 1:
                sample = references[0].sample(t)
                x_d[:], xd_dot[:] = sample.x_d, sample.xd_dot
            else:  # one sample per distinct reference, spread to its simulations
                for j, reference in enumerate(references):
                    sample = reference.sample(t)
                    samples_x[j], samples_xd[j] = sample.x_d, sample.xd_dot
                np.take(samples_x, self.reference_of, axis=0, out=x_d)
                np.take(samples_xd, self.reference_of, axis=0, out=xd_dot)
            for scene, data in scenes:
                scene.place(data, t)
            x, jac, mass, bias = self.controller.evaluate(q, qd, None if all_alive else alive)
            step = self.outer.resolve(t, q, x, jac, x_d, xd_dot, qd, everyone if all_alive else np.flatnonzero(alive))
            if any(step.errors):
                for sim, failure in enumerate(step.errors):
                    if failure is not None and alive[sim]:
                        self._stop([sim], StepFault.controller_error(failure, t))
                all_alive = self.all_alive
            v = step.v
            # eq. (11), the inner loop's law over the batch (v̇_d = 0 at the first period, as the inner loop's)
            acc = tracking_acceleration(v, previous if k > 0 else None, period, self.kv, qd)
            previous = v
            # (the simulations that read the plants' pass compensate no passive torques)
            tau_p = np.where(self.passive[:, None], self.controller.passive(), 0.0) if compensated else None
            tau = computed_torque(np.matvec(mass, acc) + bias, acc, tau_p, self.implicit if implicit else None)
            # the true state's task error, cost, limit violation and ‖J‖₂
            x_true = x if all_ideal else np.where(self.ideal[:, None], x, self.controller.positions(q_true))
            error, orientation = task.error_norms(task.error(x_d, x_true))
            h = costs.values(q_true)
            violation = range_violation(q_true, lower, upper)
            jnorm = spectral_norms(jac)
            recorded = alive.copy()
            # a finite sum proves every command finite (an overflow only sends it to the exact test)
            stepping: BoolArray | None = None
            if not (all_alive and math.isfinite(tau.sum())):
                stepping = recorded & np.isfinite(np.einsum("ij,ij->i", tau, tau))
                stepping &= np.isfinite(tau).all(axis=1)  # a huge but finite command is the plant's to refuse
            applied = self.plants.step(tau, self.substeps, stepping)
            saturated = unsaturated if applied is tau else (applied != tau).any(axis=1)
            if stepping is not None:
                saturated = saturated & stepping
            # the period's values by the trace's field names (what the record and the tally read)
            values = {
                "t": t, "q": q_true, "qd": qd_true, "x": x_true, "x_d": x_d, "error_norm": error,
                "orientation_error": orientation, "cost": h, "v_d": v, "limit_violation": violation,
                "jacobian_norm": jnorm, "tau_cmd": tau, "solve_time": step.solve_time, "failed": step.failed,
                "slack": step.slack, "tau_applied": applied, "saturated": saturated,
            }  # fmt: skip
            if k % every == 0:
                r += 1
                for name, field in fields:
                    field[r] = values[name]
                if audited:  # (the simulations not stepped keep NaN, as the per-run record)
                    distance = self.plants.period_min()
                    rec["min_distance"][r] = distance if stepping is None else np.where(stepping, distance, np.nan)
                self.lengths[recorded] = r + 1
            if buffered:
                tally.put(recorded, tuple(values[name] for name in TALLIED))
            self._faults(t, recorded, stepping)
            if progress is not None and k % 100 == 0:
                progress(k, total)
        if buffered:
            tally.flush()
        else:
            tally.count_rows({name: rec[name][: r + 1] for name in TALLIED}, self.lengths)

    def _check_state(self, t: float, q: FloatArray, qd: FloatArray) -> None:
        """Stop the simulations whose state is non-finite or faster than the divergence speed."""
        finite: BoolArray = np.asarray(np.isfinite(q).all(axis=1) & np.isfinite(qd).all(axis=1))
        fast = finite & (np.abs(np.where(finite[:, None], qd, 0.0)).max(axis=1) > DIVERGENCE_SPEED)
        self._stop(np.flatnonzero(self.alive & ~finite), StepFault.non_finite_state(t))
        self._stop(np.flatnonzero(self.alive & fast), StepFault.too_fast(t))

    def _faults(self, t: float, recorded: BoolArray, stepping: BoolArray | None) -> None:
        """Stop the simulations whose period ended in a fault (after their record, as the per-run engine).

        ``stepping``: the simulations the plants stepped (``None``: all).
        """
        if stepping is not None and not stepping.all():
            self._stop(np.flatnonzero(recorded & ~stepping), StepFault.non_finite_torque(t))
        if not self.plants.troubled():
            return
        faults = self.plants.faults
        unstable = self.plants.unstable()
        if stepping is not None:
            unstable &= stepping
        if any(faults) or unstable.any():
            stepped = np.ones(self.nsim, dtype=bool) if stepping is None else stepping
            for i in np.flatnonzero(stepped).tolist():
                if faults[i]:
                    self._stop([i], StepFault.plant_fault(faults[i], t))
                elif unstable[i]:
                    self._stop([i], StepFault.unstable(t))

    def traces(self, every: int) -> list[Trace]:
        """One :class:`Trace` per simulation, its rows up to where it stopped (views of the batch's record)."""
        traces = []
        for i, part in enumerate(self.parts):
            length = int(self.lengths[i])
            data = {name: values[:length, i] for name, values in self.rec.items()}
            detail = "; ".join(filter(None, [self.detail[i], *self.plants.warnings(i)]))
            trace = Trace(data, length, 0.0, self.status[i], detail=detail, summary=self.tally.as_dict(i))
            trace.meta = trace_meta(
                part.robot, self.plants.timestep, part.resolver, part.inner, self.control_period, every
            )
            audit = self.plants.audits[i]
            if audit is not None:
                trace.meta["collision"] = audit.summary()
            if isinstance(self.outer, BatchQP):  # how the stacked QP solved this run's steps
                trace.meta["qp_steps"] = {name: int(counts[i]) for name, counts in self.outer.solved_by.items()}
            traces.append(trace)
        return traces
