"""Numerical inverse kinematics for the start point of a run, for any arm, inside the joint ranges."""

from __future__ import annotations

import math

import numpy as np
import qpsolvers
from numpy.typing import NDArray

from redqp.errors import InputError
from redqp.registry import DEFAULT_BACKEND
from redqp.robots.model import RobotModel
from redqp.robots.taskspace import Pose

FloatArray = NDArray[np.float64]

_TWO_PI = 2.0 * math.pi
# damping above which a rejected step means no descent is left (the step is ~‖Jᵀe‖/λ² ≈ 0)
_MAX_DAMPING = 1e4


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

    Each iteration solves the box-constrained damped least-squares problem (Levenberg–Marquardt)

    .. math::
        \min_{Δq}\ \|J Δq - e\|^2 + λ^2 \|Δq\|^2 \quad \text{s.t.}\quad
        \max(q_{\min} - q, -s) \le Δq \le \min(q_{\max} - q, s),

    with ``e = x_target ⊖ f(q)`` (the task error), ``λ`` the damping and ``s`` a per-joint step
    bound [rad] (a trust region: the linearisation is only good near ``q``), with the QP solver
    daqp. A step is accepted only when it lowers ``‖e‖`` (then ``λ`` halves, down to
    ``damping``); otherwise ``λ`` grows fourfold and the step is solved again, so the iteration
    cannot cycle near a singular configuration. Unconstrained and undamped, the step is
    ``Jᵀ(J Jᵀ + λ² I)⁻¹ e``: for a redundant arm the iteration converges to a solution near the
    seed. The seed is first brought into the ranges (by :func:`wrap_into_ranges`, then clipped),
    every iterate stays inside them, and the result is wrapped by :func:`wrap_into_ranges`
    (continuous joints in (−π, π]).

    Args:
        robot: The arm; its ``lower``/``upper`` limits bound the solution (``∓inf``: no bound).
        target: Task coordinates to reach (coord_dim,).
        seed: Start of the iteration [rad] (n,).
        damping: ``λ`` (units of the task error).
        tolerance: Required ``‖e‖`` (m for position tasks; m and rad mixed for a pose).
        max_iterations: Iteration budget.
        max_step: ``s`` [rad], > 0.

    Raises:
        InputError: When ``‖e‖`` is still above ``tolerance`` after ``max_iterations`` or at a
            local minimum (typically: the target is out of reach, or reachable only outside the
            joint ranges).
    """
    q = robot.check_q(seed, "IK seed").copy()
    target = np.asarray(target, dtype=float)
    if target.shape != (robot.task.coord_dim,) or not np.all(np.isfinite(target)):
        raise InputError(
            f"IK target must be {robot.task.coord_dim} finite task coordinates ({robot.task.describe()}), "
            f"got {target.tolist()}"
        )
    q = np.clip(wrap_into_ranges(robot, q), robot.lower, robot.upper)
    eye = np.eye(robot.n)
    lam = damping
    state = robot.kinematics(q)
    e = robot.task.error(target, state.x)
    err = float(np.linalg.norm(e))
    for _ in range(max_iterations):
        if err < tolerance:
            return wrap_into_ranges(robot, q)
        jac = state.jacobian
        lb = np.maximum(robot.lower - q, -max_step)
        ub = np.minimum(robot.upper - q, max_step)
        step = qpsolvers.solve_qp(jac.T @ jac + lam**2 * eye, -jac.T @ e, lb=lb, ub=ub, solver=DEFAULT_BACKEND)
        if step is None:  # the backend gave no answer (numerical failure): report the residual reached
            break
        trial_q = np.clip(q + step, robot.lower, robot.upper)
        trial = robot.kinematics(trial_q)
        trial_e = robot.task.error(target, trial.x)
        trial_err = float(np.linalg.norm(trial_e))
        if trial_err < err:  # accept; trust the linearisation more
            q, state, e, err = trial_q, trial, trial_e, trial_err
            lam = max(0.5 * lam, damping)
        elif lam > _MAX_DAMPING:  # no step inside the ranges lowers the error: a local minimum
            break
        else:  # reject; damp more (a shorter step, closer to the gradient direction)
            lam *= 4.0
    unit = "(m, rad)" if isinstance(robot.task, Pose) else "m"
    raise InputError(
        f"inverse kinematics did not reach the start point {np.round(target, 4).tolist()} "
        f"(residual {err:.3g} {unit} within {max_iterations} iterations, inside the joint ranges); "
        "is it within the arm's reach?"
    )
