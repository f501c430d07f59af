"""Yoshikawa's manipulability measure, the paper's secondary cost (6)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from redqp.costs.base import Cost, FloatArray
from redqp.errors import InputError
from redqp.robots.model import RobotModel
from redqp.robots.taskspace import TaskSpace

_EPS = float(np.finfo(float).eps)
_SUPERSCRIPTS = str.maketrans("0123456789", "⁰¹²³⁴⁵⁶⁷⁸⁹")


def manipulability_unit(task: TaskSpace) -> str:
    """The unit of ``w = sqrt(det(J Jᵀ))`` on ``task``: ``m^k``, ``k`` its position rows.

    Each term of ``det(J Jᵀ)`` takes every task row twice, and a position row [m/rad] carries
    metres where an orientation row [rad/rad] carries none, so ``w`` is in ``m^k``: ``m²`` for a
    planar task, ``m³`` for a 3-D position task and for a pose (the product of the six singular
    values of ``[J_p; J_r]``).
    """
    return "m" + str(task.position_rows).translate(_SUPERSCRIPTS)


class Manipulability(Cost):
    r"""Manipulability ``w(q) = sqrt(det(J Jᵀ))`` of the task Jacobian, for any serial arm.

    .. math::

        w(q) = \sqrt{\det\left(J(q) J(q)^\top\right)} = \prod_{i=1}^{m} \sigma_i(J(q)),
        \qquad
        \frac{\partial w}{\partial q_k}
            = w \operatorname{tr}\left((J J^\top)^{-1} \frac{\partial J}{\partial q_k} J^\top\right)
            = \sum_{a,b} \left(\frac{\partial J}{\partial q_k}\right)_{ab} G_{ab},

    where ``σ_i`` are the singular values of ``J`` (m, n), ``∂J/∂q_k`` comes from
    :meth:`RobotModel.jacobian_derivatives`, and ``G = ∂w/∂J = w J^{†\top} = U diag(Π_{j≠i} σ_j) Vᵀ``
    (thin SVD ``J = U diag(σ) Vᵀ``). Evaluating ``w`` and ``G`` from the SVD is exact and free of
    divisions, so it stays accurate arbitrarily close to a singularity, and ``w`` is never NaN
    (``sqrt(det(JJᵀ))`` can be, when round-off makes the determinant slightly negative).

    Singularities: where ``J`` loses rank, ``w`` behaves like a cone around the singular set and
    has no gradient. Every such configuration is a global minimiser of ``w ≥ 0``, so the zero
    vector belongs to Clarke's generalised gradient there, and that is what :meth:`gradient`
    returns when ``σ_m ≤ max(m, n) · ε · σ_1`` (the rank test of ``numpy.linalg.matrix_rank``).
    Gradient ascent started exactly on a singularity therefore does not move; any perturbation
    off it does. Away from that test the gradient is the exact one.

    Task spaces: every one, with ``J`` the full task Jacobian. For a pose task ``J = [J_p; J_r]``
    (world-frame linear rows [m/rad], angular rows [rad/rad]) mixes units, and ``w`` still has a
    single one: each term of ``det(J Jᵀ)`` takes every row and every column once, so it carries
    ``m²`` per position row, and ``w`` has the unit ``m^k``, ``k`` the number of position rows
    (m² for a planar task, m³ for a 3-D position task and for a pose). Changing the length unit
    scales ``w`` by a constant (``c^k``) and so leaves its maximisers and the direction of its
    gradient unchanged; moving the tool point by an offset ``r`` (world frame) fixed to the last
    link changes ``J_p`` to ``J_p − [r]_× J_r``, a row operation of determinant 1, so the pose
    ``w`` does not depend on where on the last link the tool frame sits. The full Jacobian is used rather than
    its position rows because a pose task loses rank where ``[J_p; J_r]`` does (e.g. at a wrist
    singularity), which the position rows alone do not see. The individual singular values of a
    pose Jacobian are not unit-consistent; only their product, ``w``, is used. Maximised
    (``α > 0``) to keep away from singularities.
    """

    name = "manipulability"
    unit = "m^k"
    identity_fields = ()

    def unit_for(self, task: TaskSpace) -> str:
        """``m²`` on a planar task, ``m³`` on a 3-D position or a pose task (:func:`manipulability_unit`)."""
        return manipulability_unit(task)

    def value(self, robot: RobotModel, q: FloatArray) -> float:
        q = robot.check_q(q)
        return float(np.prod(np.linalg.svd(robot.jacobian(q), compute_uv=False)))

    def gradient(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        q = robot.check_q(q)
        jac = robot.jacobian(q)
        u, s, vt = np.linalg.svd(jac, full_matrices=False)
        if s[-1] <= max(jac.shape) * _EPS * s[0]:
            return np.zeros(robot.n)
        m = s.size
        cofactors = np.prod(np.where(np.eye(m, dtype=bool), 1.0, s), axis=1)  # Π_{j≠i} σ_j
        dw_djac = (u * cofactors) @ vt
        return np.einsum("kab,ab->k", robot.jacobian_derivatives(q), dw_djac)

    def values(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        return np.prod(np.linalg.svd(robot.stacked.jacobians(q), compute_uv=False), axis=1)

    def gradients(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        jac, derivatives = robot.stacked.jacobians_and_derivatives(q)
        u, s, vt = np.linalg.svd(jac, full_matrices=False)
        m = s.shape[1]
        cofactors = np.prod(np.where(np.eye(m, dtype=bool), 1.0, s[:, None, :]), axis=2)  # Π_{j≠i} σ_j
        dw_djac = (u * cofactors[:, None, :]) @ vt
        grads = np.einsum("skij,sij->sk", derivatives, dw_djac)
        singular = s[:, -1] <= max(jac.shape[1:]) * _EPS * s[:, 0]
        return np.where(singular[:, None], 0.0, grads)

    def __repr__(self) -> str:
        return "Manipulability()"


class PlanarManipulability3(Cost):
    r"""Closed-form manipulability of a 3-link planar arm (the paper's arm), position task (x, y).

    With the kinematics (14) (relative joint angles, ``s23 = sin(q2 + q3)``), Cauchy–Binet gives
    ``det(J Jᵀ)`` as the sum of the squared 2×2 minors of the position Jacobian (16):

    .. math::

        A = l_1 (l_2 s_2 + l_3 s_{23}), \quad B = l_3 (l_1 s_{23} + l_2 s_3), \quad
        C = l_2 l_3 s_3, \quad w = \sqrt{A^2 + B^2 + C^2},

        \frac{\partial w}{\partial q_1} = 0, \quad
        \frac{\partial w}{\partial q_2} = \frac{A l_1 (l_2 c_2 + l_3 c_{23}) + B l_1 l_3 c_{23}}{w}, \quad
        \frac{\partial w}{\partial q_3} = \frac{A l_1 l_3 c_{23} + B l_3 (l_1 c_{23} + l_2 c_3) + C l_2 l_3 c_3}{w}.

    ``w`` [m²] does not depend on ``q1``. At a singularity (``[q2, q3] = [kπ, lπ]``) the gradient is
    the zero vector, as for :class:`Manipulability`; the test used is ``w ≤ 3 ε (l1 + l2 + l3)²``.
    The formula knows only the link lengths: it is the caller's job to use it with a robot whose
    kinematics are (14) with these lengths.

    Args:
        link_lengths: ``(l1, l2, l3)`` [m], positive.

    Raises:
        InputError: ``link_lengths`` is not three positive finite numbers.
    """

    name = "manipulability"
    unit = "m²"
    identity_fields = ("link_lengths",)

    def __init__(self, link_lengths: ArrayLike) -> None:
        lengths = np.asarray(link_lengths, dtype=float)
        if lengths.shape != (3,) or not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
            raise InputError(
                f"manipulability: link_lengths must be three positive finite lengths [m], got {lengths.tolist()}"
            )
        self.link_lengths = lengths
        self._singular_tol = 3 * _EPS * float(lengths.sum()) ** 2

    def _check(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        if robot.n != 3:
            raise InputError(f"manipulability: the closed form needs a 3-joint arm, robot {robot.name!r} has {robot.n}")
        return robot.check_q(q)

    def _minors(self, q: FloatArray) -> tuple[float, float, float]:
        l1, l2, l3 = self.link_lengths
        s2, s3, s23 = np.sin(q[1]), np.sin(q[2]), np.sin(q[1] + q[2])
        return l1 * (l2 * s2 + l3 * s23), l3 * (l1 * s23 + l2 * s3), l2 * l3 * s3

    def value(self, robot: RobotModel, q: FloatArray) -> float:
        a, b, c = self._minors(self._check(robot, q))
        return float(np.sqrt(a * a + b * b + c * c))

    def gradient(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        q = self._check(robot, q)
        a, b, c = self._minors(q)
        w = float(np.sqrt(a * a + b * b + c * c))
        if w <= self._singular_tol:
            return np.zeros(3)
        l1, l2, l3 = self.link_lengths
        c2, c3, c23 = np.cos(q[1]), np.cos(q[2]), np.cos(q[1] + q[2])
        dw2 = (a * l1 * (l2 * c2 + l3 * c23) + b * l1 * l3 * c23) / w
        dw3 = (a * l1 * l3 * c23 + b * l3 * (l1 * c23 + l2 * c3) + c * l2 * l3 * c3) / w
        return np.array([0.0, dw2, dw3])

    def __repr__(self) -> str:
        return f"PlanarManipulability3(link_lengths={self.link_lengths.tolist()})"
