"""Numerical inverse kinematics for the start point of a run, for any arm."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from redqp.errors import InputError
from redqp.robots.model import RobotModel

FloatArray = NDArray[np.float64]


def damped_least_squares_ik(
    robot: RobotModel,
    target: FloatArray,
    seed: FloatArray,
    damping: float = 1e-3,
    tolerance: float = 1e-10,
    max_iterations: int = 500,
) -> FloatArray:
    r"""Solve ``f(q) = x_target`` by damped Gauss–Newton from ``seed`` [rad].

    Each iteration takes ``Δq = Jᵀ(J Jᵀ + λ² I)⁻¹ e`` with ``e = x_target ⊖ f(q)``, which for a
    redundant arm converges to a solution near the seed (the minimum-norm correction).

    Raises:
        InputError: when ``‖e‖`` is still above ``tolerance`` [m] after ``max_iterations``
            (typically: the target is out of reach).
    """
    q = robot.check_q(seed, "IK seed").copy()
    target = np.asarray(target, dtype=float)
    if target.shape != (robot.task.coord_dim,) or not np.all(np.isfinite(target)):
        raise InputError(
            f"IK target must be {robot.task.coord_dim} finite task coordinates ({robot.task.describe()}), "
            f"got {target.tolist()}"
        )
    err = np.inf
    for _ in range(max_iterations):
        state = robot.kinematics(q)
        e = robot.task.error(target, state.x)
        err = float(np.linalg.norm(e))
        if err < tolerance:
            return q
        jac = state.jacobian
        q = q + jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(robot.m), e)
    raise InputError(
        f"inverse kinematics did not reach the start point {np.round(target, 4).tolist()} "
        f"(residual {err:.3g} m after {max_iterations} iterations); is it within the arm's reach?"
    )
