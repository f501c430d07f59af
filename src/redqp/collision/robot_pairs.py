"""The monitored pairs of one robot model, evaluated at a joint configuration on a private ``MjData``.

The collision limit of the QP outer loops and the ``obstacle_distance`` cost both ask the same
question of the controllers' model (which holds the scene's obstacles): at the measured ``q``,
how far apart are the pairs, and how does each distance change with ``q``.
:class:`RobotPairs` answers it without touching the robot model's own ``MjData``, so the
answer depends on ``q`` alone, whichever engine steps the run.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from redqp.collision.distance import PairDistances
from redqp.collision.pairs import GeomPair, chain_bodies, resolve_pairs

FloatArray = NDArray[np.float64]

#: The default pair groups of a collision limit or cost: every geom of the controlled chain
#: against every obstacle.
DEFAULT_PAIRS: tuple[tuple[str, str], ...] = (("robot", "obstacles"),)


class RobotPairs:
    """The pairs of ``spec`` on ``robot``'s model, with distances up to ``cutoff``.

    The pairs of ``plant.exclude_contacts`` are left out through the model itself: a run's
    controllers' model is compiled with them as ``<exclude>`` elements (see
    :func:`~redqp.collision.scene.add_scene`), which
    :func:`~redqp.collision.pairs.resolve_pairs` drops like the file's own.

    Args:
        robot: A :class:`~redqp.robots.model.RobotModel` (its ``mj_model``, joints and dofs).
        spec: Pair groups ``[[A, B], ...]`` (:func:`~redqp.collision.pairs.resolve_pairs`).
        cutoff: Distances beyond it [m] are reported as ``cutoff`` with a zero Jacobian row.
        where: The key path of ``spec`` for messages.

    Raises:
        InputError: A group names nothing of the model (the message names ``where``).
    """

    def __init__(self, robot: Any, spec: Sequence[Sequence[Any]], cutoff: float, where: str) -> None:
        model = robot.mj_model
        self.robot = robot
        self.pairs: tuple[GeomPair, ...] = resolve_pairs(model, spec, chain_bodies(model, robot.joint_ids), where)
        self.distances = PairDistances(model, self.pairs, robot.dof_adr, cutoff)
        self.data = mujoco.MjData(model)
        self._qpos_adr = robot.qpos_adr
        self._geom_bodies = np.array([(model.geom_bodyid[p.geom1], model.geom_bodyid[p.geom2]) for p in self.pairs])
        self._geom_bodies = self._geom_bodies.reshape(-1, 2).astype(np.intp)

    def __len__(self) -> int:
        return len(self.pairs)

    def at(self, q: FloatArray, jacobian: bool = True) -> PairDistances:
        """The distances (and with ``jacobian`` their gradients ``∂d/∂q`` [m/rad]) at ``q`` [rad].

        Moving obstacles are where the robot model's own ``MjData`` has them (its ``mocap_pos``,
        which the control loop sets to ``p₀ + v t`` each period, see
        :class:`~redqp.collision.scene.Scene`).
        """
        model, data = self.robot.mj_model, self.data
        if model.nmocap:
            data.mocap_pos[:] = self.robot.data.mocap_pos
        data.qpos[self._qpos_adr] = q
        mujoco.mj_kinematics(model, data)
        if jacobian:
            mujoco.mj_comPos(model, data)  # the frames mj_jac reads
        self.distances.evaluate(data, jacobian)
        return self.distances

    @property
    def moving(self) -> bool:
        """Whether the robot's scene moves some obstacle (then :meth:`drift` can be nonzero)."""
        scene = self.robot.scene
        return scene is not None and scene.moving

    def drift(self, rows: NDArray[np.intp]) -> FloatArray:
        """``ḋ_o = n̂ᵀ (v_{o,2} − v_{o,1})`` [m/s] of the pairs ``rows`` (indices) at the last :meth:`at`.

        The rate at which the scene's moving obstacles alone change each distance: ``v_{o,k}``
        the velocity [m/s] of geom ``k``'s body (obstacles translate at constant velocity, so
        every point of one moves alike; zero for the arm and for fixed obstacles).
        """
        scene = self.robot.scene
        if scene is None or not scene.moving:
            return np.zeros(len(rows))
        velocity = scene.body_velocity()
        bodies = self._geom_bodies[rows]
        relative = velocity[bodies[:, 1]] - velocity[bodies[:, 0]]
        return np.einsum("ij,ij->i", self.distances.normal[rows], relative)
