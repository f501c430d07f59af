"""Numerical inverse kinematics for the start point of a run, for any arm, inside the joint ranges."""

from __future__ import annotations

import math

import numpy as np
import qpsolvers
from numpy.typing import NDArray

from redqp.errors import InputError
from redqp.robots.model import RobotModel
from redqp.robots.taskspace import Pose

FloatArray = NDArray[np.float64]

_TWO_PI = 2.0 * math.pi


def wrap_into_ranges(robot: RobotModel, q: FloatArray) -> FloatArray:
    """``q`` [rad] with each angle replaced by an equivalent one (``q_i + 2πk``) where that helps.

    A joint without a range (continuous) is mapped into (−π, π]; a joint outside its range is
    moved into it when some ``q_i + 2πk`` lies inside; every other angle is left as it is.
    The forward kinematics is unchanged: the joints are hinges.
    """
    out = np.array(q, dtype=float)
    for i in range(robot.n):
        lo, hi = robot.lower[i], robot.upper[i]
        if not (math.isfinite(lo) and math.isfinite(hi)):
            wrapped = math.remainder(out[i], _TWO_PI)  # in [−π, π]
            out[i] = math.pi if wrapped == -math.pi else wrapped
        elif not lo <= out[i] <= hi:
            candidate = out[i] + _TWO_PI * math.ceil((lo - out[i]) / _TWO_PI)
            if candidate <= hi:
                out[i] = candidate
    return out


def damped_least_squares_ik(
    robot: RobotModel,
    target: FloatArray,
    seed: FloatArray,
    damping: float = 1e-3,
    tolerance: float = 1e-10,
    max_iterations: int = 500,
    max_step: float = 0.5,
) -> FloatArray:
    r"""Solve ``f(q) = x_target`` by damped Gauss–Newton from ``seed`` [rad], inside the joint ranges.

    Each iteration solves the box-constrained damped least-squares problem

    .. math::
        \min_{Δq}\ \|J Δq - e\|^2 + λ^2 \|Δq\|^2 \quad \text{s.t.}\quad
        \max(q_{\min} - q, -s) \le Δq \le \min(q_{\max} - q, s),

    with ``e = x_target ⊖ f(q)`` (the task error), ``λ`` the damping and ``s`` a per-joint step
    bound [rad] (a trust region: the linearisation is only good near ``q``), with the QP solver
    daqp. Unconstrained, the step is ``Jᵀ(J Jᵀ + λ² I)⁻¹ e``: for a redundant arm the iteration
    converges to a solution near the seed. The seed is first brought into the ranges (by
    :func:`wrap_into_ranges`, then clipped), every iterate stays inside them, and the result is
    wrapped by :func:`wrap_into_ranges` (continuous joints in (−π, π]).

    Args:
        robot: The arm; its ``lower``/``upper`` limits bound the solution (``∓inf``: no bound).
        target: Task coordinates to reach (coord_dim,).
        seed: Start of the iteration [rad] (n,).
        damping: ``λ`` (units of the task error).
        tolerance: Required ``‖e‖`` (m for position tasks; m and rad mixed for a pose).
        max_iterations: Iteration budget.
        max_step: ``s`` [rad], > 0.

    Raises:
        InputError: When ``‖e‖`` is still above ``tolerance`` after ``max_iterations``
            (typically: the target is out of reach, or reachable only outside the joint ranges).
    """
    q = robot.check_q(seed, "IK seed").copy()
    target = np.asarray(target, dtype=float)
    if target.shape != (robot.task.coord_dim,) or not np.all(np.isfinite(target)):
        raise InputError(
            f"IK target must be {robot.task.coord_dim} finite task coordinates ({robot.task.describe()}), "
            f"got {target.tolist()}"
        )
    q = np.clip(wrap_into_ranges(robot, q), robot.lower, robot.upper)
    regulariser = damping**2 * np.eye(robot.n)
    err = np.inf
    for _ in range(max_iterations):
        state = robot.kinematics(q)
        e = robot.task.error(target, state.x)
        err = float(np.linalg.norm(e))
        if err < tolerance:
            return wrap_into_ranges(robot, q)
        jac = state.jacobian
        lb = np.maximum(robot.lower - q, -max_step)
        ub = np.minimum(robot.upper - q, max_step)
        step = qpsolvers.solve_qp(jac.T @ jac + regulariser, -jac.T @ e, lb=lb, ub=ub, solver="daqp")
        if step is None:  # daqp gave no answer (numerical failure): report the residual reached
            break
        q = np.clip(q + step, robot.lower, robot.upper)
    unit = "(m, rad)" if isinstance(robot.task, Pose) else "m"
    raise InputError(
        f"inverse kinematics did not reach the start point {np.round(target, 4).tolist()} "
        f"(residual {err:.3g} {unit} after {max_iterations} iterations, inside the joint ranges); "
        "is it within the arm's reach?"
    )
