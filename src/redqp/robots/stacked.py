"""A robot's kinematic and gravity queries at a stack of configurations, on one ``mujoco.batch.Batch``.

:class:`StackedQueries` answers, for ``k`` configurations at once, what
:class:`~redqp.robots.model.RobotModel` answers for one: the task Jacobian, its exact partial
derivatives, the gravity torques and the potential energy. The position stage (and, for the
gravity torques, the velocity stage at rest) runs for all of them in C; the formulas are the
single-configuration ones on stacked arrays. The vectorised costs and the lockstep engine use it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import mujoco.batch
import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from redqp.robots.model import RobotModel

FloatArray = NDArray[np.float64]


#: The ``MjData`` fields the queries read.
_OUTPUTS = ("site_xpos", "xaxis", "xanchor", "xipos", "qfrc_bias")


class StackedQueries:
    """The stacked queries of ``robot`` (one batch per stack size, made on first use).

    Args:
        robot: The model queried (its own ``MjModel``; the batch works on a copy).
    """

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self._batches: dict[int, mujoco.batch.Batch] = {}
        self._fields: dict[int, dict[str, FloatArray]] = {}

    def _at(self, q: FloatArray, stage: mujoco.mjtStage = mujoco.mjtStage.mjSTAGE_POS) -> dict[str, FloatArray]:
        """The fields of a batch of ``len(q)`` simulations at ``q`` (k, n), at rest, its stages up to ``stage`` run."""
        fields = self._fields.get(len(q))
        if fields is None:
            batch = self._batches[len(q)] = mujoco.batch.Batch(self.robot.mj_model, len(q), nthread=1)
            # bound once: an output is filled by the calls after it is bound
            fields = self._fields[len(q)] = {name: batch.bind(name) for name in ("qpos", "qvel", *_OUTPUTS)}
        fields["qpos"][:, self.robot.qpos_adr] = q
        fields["qvel"][:] = 0.0
        self._batches[len(q)].forward(stage=stage)
        return fields

    def _frames(self, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The joints' world axes and anchors (k, n, 3) and the site position (k, 3) at ``q``."""
        fields, ids = self._at(q), self.robot.joint_ids
        return fields["xaxis"][:, ids], fields["xanchor"][:, ids], fields["site_xpos"][:, self.robot.site_id]

    def jacobians(self, q: FloatArray) -> FloatArray:
        """Task Jacobians ``J(q_i)`` (k, m, n)."""
        return self.robot.derivatives().jacobian_of_frames(*self._frames(q), self.robot.task)

    def jacobians_and_derivatives(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``J(q_i)`` (k, m, n) and ``∂J/∂q_k`` (k, n, m, n) (see :meth:`RobotModel.jacobian_derivatives`)."""
        frames, chain = self._frames(q), self.robot.derivatives()
        return chain.jacobian_of_frames(*frames, self.robot.task), chain.of_frames(*frames, self.robot.task)

    def gravity(self, q: FloatArray) -> FloatArray:
        """Gravity torques ``g(q_i)`` [N m] (k, n): the bias at rest."""
        return np.array(self._at(q, mujoco.mjtStage.mjSTAGE_VEL)["qfrc_bias"][:, self.robot.dof_adr])

    def potential_energy(self, q: FloatArray) -> FloatArray:
        """``U(q_i) = −Σ m_j gᵀ c_j`` [J] (k,), as :meth:`RobotModel.potential_energy`."""
        m = self.robot.mj_model
        if m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_GRAVITY:
            return np.zeros(len(q))
        xipos = self._at(q)["xipos"]
        return -np.sum((m.body_mass[:, None] * xipos * m.opt.gravity).reshape(len(q), -1), axis=1)
