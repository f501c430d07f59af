"""mink as a peer outer loop: same task velocity as eq. (10), secondary emulations, limits, failures."""

from __future__ import annotations

import time
from pathlib import Path

import mink
import numpy as np
import pytest

from redqp.costs import CustomCost, JointLimitDistance, Manipulability, PotentialEnergy
from redqp.errors import InputError
from redqp.resolvers import mink_peer
from redqp.resolvers.mink_peer import MinkResolver
from redqp.resolvers.pseudoinverse import PseudoinverseResolver, task_velocity
from redqp.robots import Position3D, RobotModel, paper_arm
from redqp.robots.arm7 import arm7
from redqp.robots.taskspace import Pose
from redqp.trajectories import TrajectorySample

GEN3 = Path(__file__).resolve().parents[1] / "robots" / "menagerie" / "gen3_nomesh.xml"
ROBOTS = {"paper_arm": paper_arm, "arm7": arm7, "arm7_pose": lambda: arm7(Pose())}
K = 35.0


def _states(robot, count, seed, min_singular_value=0.05):
    """Random (state, reference) pairs inside the middle 60 % of the joint ranges, away from singularities.

    Near a singularity mink's damping ε biases v by ~ε/σ_min² along the weak direction, as any
    damped solver does; ``σ_min(J) ≥ 0.05`` keeps that bias below 1e-7.
    """
    rng = np.random.default_rng(seed)
    lo = 0.8 * robot.lower + 0.2 * robot.upper
    hi = 0.2 * robot.lower + 0.8 * robot.upper
    produced = 0
    while produced < count:
        q = rng.uniform(lo, hi)
        state = robot.kinematics(q)
        if np.linalg.svd(state.jacobian, compute_uv=False)[-1] < min_singular_value:
            continue
        produced += 1
        if isinstance(robot.task, Pose):
            x_d = robot.kinematics(q + 0.01 * rng.normal(size=robot.n)).x
        else:
            x_d = state.x + 0.01 * rng.normal(size=robot.m)
        yield state, TrajectorySample(0.0, x_d, 0.1 * rng.normal(size=robot.m))


def _command(robot, state, ref):
    return task_velocity(robot.task, np.full(robot.m, K), ref.x_d, ref.xd_dot, state.x)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_mink_realises_the_same_task_velocity_as_the_pseudoinverse(name):
    """With α = 0 and limits far away, J v = ẋ_d + K x̃ to 1e-6 and v = J†u (min-norm) to 1e-5."""
    robot = ROBOTS[name]()
    peer = MinkResolver(robot, K)
    reference = PseudoinverseResolver(robot, K)
    for state, ref in _states(robot, 50, seed=3):
        step = peer.resolve(state, ref, np.zeros(robot.n))
        assert step.status == "ok"
        assert not step.failed
        u = _command(robot, state, ref)
        assert np.linalg.norm(state.jacobian @ step.v - u) < 1e-6 * max(1.0, np.linalg.norm(u))
        v_ref = reference.resolve(state, ref, np.zeros(robot.n)).v
        assert np.linalg.norm(step.v - v_ref) < 1e-5 * np.linalg.norm(v_ref)


@pytest.mark.parametrize(
    ("cost", "alpha"), [(JointLimitDistance(), -20.0), (PotentialEnergy(), -0.32), (Manipulability(), 45.0)]
)
@pytest.mark.parametrize("name", ["paper_arm", "arm7"])
def test_gradient_step_task_approximates_gradient_projection(name, cost, alpha):
    """The gradient-step emulation keeps J v = u to 1e-5 and its null-space part is α N ∇H."""
    robot = ROBOTS[name]()
    peer = MinkResolver(robot, K, alpha, cost)
    reference = PseudoinverseResolver(robot, K, alpha, cost)
    for state, ref in _states(robot, 30, seed=4):
        step = peer.resolve(state, ref, np.zeros(robot.n))
        assert step.status == "ok"
        u = _command(robot, state, ref)
        assert np.linalg.norm(state.jacobian @ step.v - u) < 1e-5 * max(1.0, np.linalg.norm(u))
        v_ref = reference.resolve(state, ref, np.zeros(robot.n)).v
        assert np.linalg.norm(step.v - v_ref) < 1e-4 * np.linalg.norm(v_ref)


@pytest.mark.parametrize("secondary", ["gradient", "posture"])
def test_secondary_term_moves_toward_mid_range(secondary):
    """With α < 0 on cost (4), the secondary part Δv of v (v minus v at α = 0) descends.

    The gradient emulation descends H itself (∇H·Δv < 0). The posture task descends its own
    objective ‖q − q̄‖² ((q − q̄)·Δv < 0): it equals cost (4) only for equal joint ranges, and the
    paper's arm has 180° on joint 1 and 300° on joints 2-3.
    """
    robot = paper_arm()
    cost = JointLimitDistance()
    lower, upper = cost.limits(robot)
    plain = MinkResolver(robot, K)
    peer = MinkResolver(robot, K, -20.0, cost, secondary=secondary)
    for state, ref in _states(robot, 30, seed=5):
        step = peer.resolve(state, ref, np.zeros(robot.n))
        assert step.status == "ok"
        u = _command(robot, state, ref)
        assert np.linalg.norm(state.jacobian @ step.v - u) < 1e-5 * max(1.0, np.linalg.norm(u))
        delta = step.v - plain.resolve(state, ref, np.zeros(robot.n)).v
        descent = cost.gradient(robot, state.q) if secondary == "gradient" else state.q - 0.5 * (lower + upper)
        assert descent @ delta < 0.0


def test_posture_task_uses_only_the_joints_with_a_range():
    """Gen3 (joints 1, 3, 5, 7 continuous): the posture target is finite, the continuous joints weigh 0.

    The step stays the commanded task velocity, and its secondary part descends ‖q − q̄‖² over the
    ranged joints. The gain counts the 3 ranged joints: g = −α Δt mean(1/(3 Δᵢ²)).
    """
    robot = RobotModel.from_xml(GEN3, "pinch_site", Position3D())
    ranged = np.isfinite(robot.lower)
    cost = JointLimitDistance()
    plain = MinkResolver(robot, K)
    peer = MinkResolver(robot, K, -20.0, cost, secondary="posture")
    posture = peer.tasks[-1]
    assert isinstance(posture, mink.PostureTask)
    assert np.all(np.isfinite(posture.target_q))
    np.testing.assert_array_equal(posture.cost[robot.dof_adr] > 0.0, ranged)
    span = robot.upper[ranged] - robot.lower[ranged]
    assert posture.gain == pytest.approx(20.0 * 1e-3 * np.mean(1.0 / (3 * span**2)), rel=1e-12)
    centre = 0.5 * (robot.lower[ranged] + robot.upper[ranged])
    home = robot.keyframe("home")
    for offset in np.random.default_rng(6).uniform(-0.3, 0.3, (10, robot.n)):
        state = robot.kinematics(home + offset)
        ref = TrajectorySample(0.0, state.x + 0.005, np.array([0.05, 0.0, -0.02]))
        step = peer.resolve(state, ref, np.zeros(robot.n))
        assert step.status == "ok"
        u = _command(robot, state, ref)
        assert np.linalg.norm(state.jacobian @ step.v - u) < 1e-5 * max(1.0, np.linalg.norm(u))
        delta = step.v - plain.resolve(state, ref, np.zeros(robot.n)).v
        assert (state.q[ranged] - centre) @ delta[ranged] < 0.0


def test_posture_mode_only_expresses_the_joint_limit_cost():
    """secondary='posture' rejects other costs and α ≥ 0, naming the alternative."""
    robot = paper_arm()
    with pytest.raises(InputError, match="expresses only the joint-limit cost"):
        MinkResolver(robot, K, -0.32, PotentialEnergy(), secondary="posture")
    with pytest.raises(InputError, match="needs alpha < 0"):
        MinkResolver(robot, K, 20.0, JointLimitDistance(), secondary="posture")


def test_configuration_limit_keeps_the_next_step_inside_the_range():
    """Near an upper limit, a command that pushes through it yields q + v dt ≤ q_max (mink's gain 0.95)."""
    robot = paper_arm()
    assert not robot.mj_model.jnt_limited.any()  # the plant does not enforce its ranges
    peer = MinkResolver(robot, K)
    q = np.array(np.radians([300.0, 40.0, 0.0]))
    q[2] = robot.upper[2] - 1e-4
    state = robot.kinematics(q)
    u = state.jacobian[:, 2] * 1.0  # the task velocity of joint 3 moving up at 1 rad/s
    ref = TrajectorySample(0.0, state.x, u)
    unconstrained = PseudoinverseResolver(robot, K).resolve(state, ref, np.zeros(3)).v
    assert q[2] + unconstrained[2] * peer.control_period > robot.upper[2]
    step = peer.resolve(state, ref, np.zeros(3))
    assert step.status == "ok"
    q_next = q + step.v * peer.control_period
    assert np.all(q_next <= robot.upper + 1e-12)
    assert np.all(q_next >= robot.lower - 1e-12)
    assert step.v[2] * peer.control_period == pytest.approx(0.95e-4, abs=1e-9)
    assert not robot.mj_model.jnt_limited.any()  # mink got a private copy


def test_failures_return_finite_fallbacks(monkeypatch):
    """A NaN reference, a mink failure and a NaN solution each give a finite v with failed=True."""
    robot = paper_arm()
    state, ref = next(_states(robot, 1, seed=6))
    peer = MinkResolver(robot, K, fallback="hold")
    good = peer.resolve(state, ref, np.zeros(3))
    assert good.status == "ok"

    bad_ref = TrajectorySample(0.0, np.array([np.nan, 0.0]), ref.xd_dot)
    step = peer.resolve(state, bad_ref, np.zeros(3))
    assert (step.failed, step.status) == (True, "fallback:nonfinite_input")
    np.testing.assert_array_equal(step.v, good.v)

    def raise_no_solution(*args, **kwargs):
        raise mink.NoSolutionFound("daqp")

    monkeypatch.setattr(mink_peer.mink, "solve_ik", raise_no_solution)
    zero = MinkResolver(robot, K)
    step = zero.resolve(state, ref, np.zeros(3))
    assert (step.failed, step.status) == (True, "fallback:no_solution")
    np.testing.assert_array_equal(step.v, np.zeros(3))

    monkeypatch.setattr(mink_peer.mink, "solve_ik", lambda *args, **kwargs: np.full(3, np.nan))
    step = zero.resolve(state, ref, np.zeros(3))
    assert (step.failed, step.status) == (True, "fallback:nonfinite_solution")
    assert np.all(np.isfinite(step.v))


def test_solve_time_covers_the_secondary_gradient():
    """The step's solve_time includes the cost gradient (as the other outer loops' does), not only mink's QP."""
    robot = paper_arm()
    state, ref = next(_states(robot, 1, seed=7))
    delay = 0.02  # [s]

    def slow_gradient(q):
        time.sleep(delay)
        return JointLimitDistance().gradient(robot, q)

    cost = CustomCost(lambda q: JointLimitDistance().value(robot, q), slow_gradient, name="slow")
    step = MinkResolver(robot, K, -20.0, cost).resolve(state, ref, np.zeros(3))
    assert step.status == "ok"
    assert step.solve_time >= delay


def test_closed_kinematic_loop_tracks_like_the_pseudoinverse():
    """Integrating q += v dt for 0.5 s on a circle, mink and eq. (10) stay within 1e-6 rad."""
    robot = paper_arm()
    cost = JointLimitDistance()
    peer = MinkResolver(robot, K, -20.0, cost)
    reference = PseudoinverseResolver(robot, K, -20.0, cost)
    q0 = np.radians([355.7, 13.8, 125.5])
    centre, radius, omega = np.array([0.30, 0.25]), 0.10, 2 * np.pi / 10.0
    q_peer, q_ref = q0.copy(), q0.copy()
    for k in range(500):
        t = k * peer.control_period
        x_d = centre + radius * np.array([np.cos(omega * t), np.sin(omega * t)])
        xd_dot = radius * omega * np.array([-np.sin(omega * t), np.cos(omega * t)])
        ref = TrajectorySample(t, x_d, xd_dot)
        q_peer = q_peer + peer.resolve(robot.kinematics(q_peer), ref, np.zeros(3)).v * peer.control_period
        q_ref = q_ref + reference.resolve(robot.kinematics(q_ref), ref, np.zeros(3)).v * peer.control_period
    assert np.abs(q_peer - q_ref).max() < 1e-6


def test_invalid_arguments_name_the_allowed_values():
    """Unknown solver, secondary mode or fallback, and a bad limit gain, raise InputError."""
    robot = paper_arm()
    with pytest.raises(InputError, match="available"):
        MinkResolver(robot, solver="no-such-solver")
    with pytest.raises(InputError, match="allowed"):
        MinkResolver(robot, K, -1.0, JointLimitDistance(), secondary="strict")
    with pytest.raises(InputError, match="allowed"):
        MinkResolver(robot, fallback="nan")
    with pytest.raises(InputError, match=r"\(0, 1\]"):
        MinkResolver(robot, configuration_limit_gain=1.5)
    with pytest.raises(InputError, match="needs a secondary cost"):
        MinkResolver(robot, alpha=1.0)


def test_velocity_limit_bounds_every_joint_speed():
    """With velocity_limit = 0.05 rad/s, |vᵢ| ≤ 0.05 even when eq. (10) asks for more."""
    robot = paper_arm()
    peer = MinkResolver(robot, K, velocity_limit=0.05)
    for state, ref in _states(robot, 10, seed=7):
        step = peer.resolve(state, ref, np.zeros(robot.n))
        assert step.status == "ok"
        assert np.abs(step.v).max() <= 0.05 + 1e-9
