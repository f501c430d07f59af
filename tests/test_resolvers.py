"""The closed-form outer loops: eq. (10), its projector, and the damped variant."""

from __future__ import annotations

import re

import numpy as np
import pytest

from redqp.costs import JointLimitDistance, Manipulability
from redqp.errors import InputError
from redqp.resolvers.pseudoinverse import (
    DampedPseudoinverseResolver,
    PseudoinverseResolver,
    null_space_projector,
    right_pseudoinverse,
)
from redqp.robots import paper_arm
from redqp.robots.arm7 import arm7
from redqp.robots.planar import planar_chain
from redqp.trajectories import TrajectorySample

ROBOTS = {"paper_arm": paper_arm, "planar_7": lambda: planar_chain(7), "arm7": arm7}


def _random_q(robot, rng):
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    return rng.uniform(lo, hi)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_null_space_projector_is_idempotent_and_annihilated_by_j(name):
    """N = I − J†J satisfies J N = 0, N² = N and Nᵀ = N over random states."""
    robot = ROBOTS[name]()
    rng = np.random.default_rng(1)
    for _ in range(100):
        jac = robot.jacobian(_random_q(robot, rng))
        proj = null_space_projector(jac, right_pseudoinverse(jac))
        assert np.abs(jac @ proj).max() < 1e-10
        assert np.abs(proj @ proj - proj).max() < 1e-10
        assert np.abs(proj - proj.T).max() < 1e-10


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_pseudoinverse_output_realises_task_velocity_and_projects_gradient(name):
    """J v_d = ẋ_d + K x̃ exactly, and v_d − J†u equals α N ∇H (eq. (10))."""
    robot = ROBOTS[name]()
    cost = JointLimitDistance()
    rng = np.random.default_rng(2)
    resolver = PseudoinverseResolver(robot, gain=35.0, alpha=-3.0, cost=cost)
    for _ in range(100):
        q = _random_q(robot, rng)
        state = robot.kinematics(q)
        ref = TrajectorySample(0.0, state.x + rng.normal(scale=0.01, size=robot.m), rng.normal(size=robot.m))
        v = resolver.resolve(state, ref, np.zeros(robot.n)).v
        u = ref.xd_dot + 35.0 * (ref.x_d - state.x)
        jac = state.jacobian
        j_pinv = np.linalg.pinv(jac)
        assert np.allclose(jac @ v, u, atol=1e-9)
        expected_null = -3.0 * (np.eye(robot.n) - j_pinv @ jac) @ cost.gradient(robot, q)
        assert np.allclose(v - j_pinv @ u, expected_null, atol=1e-9)


def test_damped_equals_undamped_away_from_singularities():
    """Above the singular-value threshold the damped law is exactly eq. (10)."""
    robot = paper_arm()
    rng = np.random.default_rng(3)
    plain = PseudoinverseResolver(robot, 35.0, 2.0, Manipulability())
    damped = DampedPseudoinverseResolver(robot, 35.0, 2.0, Manipulability(), epsilon=1e-3)
    checked = 0
    for _ in range(200):
        q = _random_q(robot, rng)
        state = robot.kinematics(q)
        if np.linalg.svd(state.jacobian, compute_uv=False)[-1] < 1e-3:
            continue
        ref = TrajectorySample(0.0, state.x + 0.01, np.ones(2) * 0.1)
        assert np.allclose(plain.resolve(state, ref, np.zeros(3)).v, damped.resolve(state, ref, np.zeros(3)).v)
        checked += 1
    assert checked > 150


def test_damped_stays_bounded_at_a_singularity():
    """At q2 = q3 = 0 (singular) the damped command is finite and bounded; J JT is singular there."""
    robot = paper_arm()
    q = np.radians([300.0, 0.0, 0.0])
    state = robot.kinematics(q)
    assert np.linalg.svd(state.jacobian, compute_uv=False)[-1] < 1e-12
    ref = TrajectorySample(0.0, state.x * 1.2, np.array([0.1, 0.1]))
    damped = DampedPseudoinverseResolver(robot, 35.0)
    v = damped.resolve(state, ref, np.zeros(3)).v
    assert np.all(np.isfinite(v))
    assert np.linalg.norm(v) < 1e3
    assert damped.damping(state.jacobian) == pytest.approx(damped.max_damping**2)


def test_alpha_without_cost_is_rejected():
    """A non-zero α needs a cost; the message says how to fix it."""
    with pytest.raises(InputError, match=re.escape("alpha = -20.0 needs a secondary cost; give cost=... or alpha=0")):
        PseudoinverseResolver(paper_arm(), 35.0, -20.0)


@pytest.mark.parametrize(
    ("gain", "message"),
    [
        (-1.0, "outer-loop gain K must be finite and > 0, got [-1.0, -1.0]"),
        ([1.0, 2.0, 3.0], "outer-loop gain K must be a scalar or have 2 entries, got shape (3,)"),
        (np.nan, "outer-loop gain K must be finite and > 0, got [nan, nan]"),
    ],
)
def test_bad_gains_are_rejected(gain, message):
    """Gains must be positive, finite and of the task's size."""
    with pytest.raises(InputError, match=re.escape(message)):
        PseudoinverseResolver(paper_arm(), gain)
