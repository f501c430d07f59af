"""A robot's kinematic and gravity queries at a stack of configurations, on one ``mujoco.batch.Batch``.

:class:`StackedQueries` answers, for ``k`` configurations at once, what
:class:`~redqp.robots.model.RobotModel` answers for one: the task Jacobian, its exact partial
derivatives, the gravity torques and the potential energy. The position stage (and, for the
gravity torques, the velocity stage at rest) runs for all of them in C; the formulas are the
single-configuration ones on stacked arrays. The vectorised costs and the batched engine use it.

Each stack size keeps its last configurations (by their bytes): a query at the same ``q`` (a
cost's gradient and then its value within one control period) reuses the stages already run
and the Jacobians already formed, which are the same numbers.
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


class _Formed:
    """What the queries formed from one stack's stages at one ``q``: its frames and Jacobians."""

    __slots__ = ("derivatives", "frames", "jacobian")

    def __init__(self) -> None:
        self.frames: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self.jacobian: FloatArray | None = None
        self.derivatives: FloatArray | None = None


class StackedQueries:
    """The stacked queries of ``robot`` (one batch per stack size, made on first use).

    The arrays returned are the caller's to read, not to modify (a query at the same ``q``
    returns them again).

    Args:
        robot: The model queried (its own ``MjModel``; the batch works on a copy).
    """

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self._batches: dict[int, mujoco.batch.Batch] = {}
        self._fields: dict[int, dict[str, FloatArray]] = {}
        # per stack size: the bytes of the last q, the stage run there, and what was formed from it
        self._last: dict[int, tuple[bytes, int, _Formed]] = {}

    def _at(self, q: FloatArray, stage: mujoco.mjtStage = mujoco.mjtStage.mjSTAGE_POS) -> dict[str, FloatArray]:
        """The fields of a batch of ``len(q)`` simulations at ``q`` (k, n), at rest, its stages up to ``stage`` run."""
        fields = self._fields.get(len(q))
        if fields is None:
            batch = self._batches[len(q)] = mujoco.batch.Batch(self.robot.mj_model, len(q), nthread=1)
            # bound once: an output is filled by the calls after it is bound
            fields = self._fields[len(q)] = {name: batch.bind(name) for name in ("qpos", "qvel", *_OUTPUTS)}
        key = q.tobytes()
        last = self._last.get(len(q))
        if last is not None and last[0] == key and last[1] >= int(stage):
            return fields
        fields["qpos"][:, self.robot.qpos_adr] = q
        fields["qvel"][:] = 0.0
        self._batches[len(q)].forward(stage=stage)
        self._last[len(q)] = (key, int(stage), last[2] if last is not None and last[0] == key else _Formed())
        return fields

    def _frames(self, q: FloatArray) -> tuple[_Formed, tuple[FloatArray, FloatArray, FloatArray]]:
        """What was formed at ``q``, and the joints' world axes and anchors (k, n, 3) and the site position (k, 3)."""
        fields = self._at(q)
        formed = self._last[len(q)][2]
        if formed.frames is None:
            ids = self.robot.joint_ids
            formed.frames = (
                fields["xaxis"][:, ids],
                fields["xanchor"][:, ids],
                fields["site_xpos"][:, self.robot.site_id],
            )
        return formed, formed.frames

    def jacobians(self, q: FloatArray) -> FloatArray:
        """Task Jacobians ``J(q_i)`` (k, m, n)."""
        formed, frames = self._frames(q)
        if formed.jacobian is None:
            formed.jacobian = self.robot.derivatives().jacobian_of_frames(*frames, self.robot.task)
        return formed.jacobian

    def jacobians_and_derivatives(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``J(q_i)`` (k, m, n) and ``∂J/∂q_k`` (k, n, m, n) (see :meth:`RobotModel.jacobian_derivatives`)."""
        jacobian = self.jacobians(q)
        formed, frames = self._frames(q)
        if formed.derivatives is None:
            formed.derivatives = self.robot.derivatives().of_frames(*frames, self.robot.task)
        return jacobian, formed.derivatives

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
