"""Robot models: the paper's arm in closed form against MuJoCo, generated chains, arm7, errors."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pytest

from redqp.errors import InputError, ModelError
from redqp.robots import (
    ARM7_HOME,
    AnalyticPaperArm,
    LinkParameters,
    PaperArmParameters,
    PlanarPosition,
    Pose,
    Position3D,
    RobotModel,
    arm7,
    builtin_robot,
    builtin_robot_names,
    paper_arm,
    paper_arm_xml,
    planar_chain,
)

N_STATES = 100
FD_STEP = 1e-6


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20130515)


@pytest.fixture(scope="module")
def analytic() -> AnalyticPaperArm:
    return AnalyticPaperArm()


@pytest.fixture(scope="module")
def mj_arm() -> RobotModel:
    return paper_arm()


def random_states(robot: RobotModel, rng: np.random.Generator, count: int = N_STATES) -> list[tuple]:
    """Pairs (q within the joint limits, q̇ uniform in ±3 rad/s)."""
    return [(rng.uniform(robot.lower, robot.upper), rng.uniform(-3.0, 3.0, robot.n)) for _ in range(count)]


def assert_relative(actual: np.ndarray | float, expected: np.ndarray | float, tol: float) -> None:
    """‖actual − expected‖∞ ≤ tol · max(‖expected‖∞, 1e-12)."""
    a, e = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert a.shape == e.shape
    scale = max(float(np.max(np.abs(e))), 1e-12)
    assert float(np.max(np.abs(a - e))) <= tol * scale, f"{a} != {e}"


def central_difference(fun: Callable[[np.ndarray], np.ndarray | float], q: np.ndarray) -> np.ndarray:
    """Stack of (fun(q + h eₖ) − fun(q − h eₖ)) / 2h over k (first axis k)."""
    steps = np.eye(q.size) * FD_STEP
    return np.stack([(np.asarray(fun(q + e)) - np.asarray(fun(q - e))) / (2.0 * FD_STEP) for e in steps])


# -- the paper's arm: closed form = MuJoCo ---------------------------------------------------------
def test_start_configuration_reaches_paper_start_point(analytic: AnalyticPaperArm, mj_arm: RobotModel) -> None:
    """f([270°, 175°, 0°]) ≈ (0.0546, 0.3110) m, analytically and in MuJoCo."""
    q0 = np.radians([270.0, 175.0, 0.0])
    np.testing.assert_allclose(analytic.position(q0), [0.0546, 0.3110], atol=1e-4)
    np.testing.assert_allclose(mj_arm.position(q0), [0.0546, 0.3110], atol=1e-4)


def test_hanging_configuration_points_down(analytic: AnalyticPaperArm) -> None:
    """The configuration q = [270°, 0, 0] stretches the arm straight down along −y."""
    np.testing.assert_allclose(analytic.position(np.radians([270.0, 0.0, 0.0])), [0.0, -3 * 0.3134], atol=1e-12)


def test_mjcf_uses_reconstructed_parameters(mj_arm: RobotModel) -> None:
    """The compiled MJCF carries the explicit inertials, limits, torque bounds and gravity."""
    p, m = PaperArmParameters(), mj_arm.mj_model
    np.testing.assert_array_equal(m.body_mass[1:], p.masses)
    np.testing.assert_array_equal(m.body_ipos[1:, 0], p.coms)
    np.testing.assert_array_equal(m.body_inertia[1:, 2], p.inertias)
    np.testing.assert_array_equal(mj_arm.lower, p.q_lower)
    np.testing.assert_array_equal(mj_arm.upper, p.q_upper)
    np.testing.assert_array_equal(mj_arm.torque_limits, p.torque_limits)
    np.testing.assert_array_equal(m.opt.gravity, [0.0, -p.g0, 0.0])
    assert not m.jnt_limited.any()
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert mj_arm.joint_names == ("q1", "q2", "q3")


def test_kinematics_match_mujoco(analytic: AnalyticPaperArm, mj_arm: RobotModel, rng: np.random.Generator) -> None:
    """Analytic f(q) and J(q) equal MuJoCo's to 1e-9 relative."""
    for q, _ in random_states(mj_arm, rng):
        assert_relative(analytic.position(q), mj_arm.position(q), 1e-9)
        assert_relative(analytic.jacobian(q), mj_arm.jacobian(q), 1e-9)


def test_dynamics_match_mujoco(analytic: AnalyticPaperArm, mj_arm: RobotModel, rng: np.random.Generator) -> None:
    """Analytic M(q), C(q, q̇) q̇ + g(q) and g(q) equal mj_fullM and qfrc_bias to 1e-9 relative."""
    for q, qd in random_states(mj_arm, rng):
        assert_relative(analytic.mass_matrix(q), mj_arm.mass_matrix(q), 1e-9)
        assert_relative(analytic.bias(q, qd), mj_arm.bias(q, qd), 1e-9)
        assert_relative(analytic.gravity(q), mj_arm.gravity(q), 1e-9)


def test_mass_matrix_derivative_minus_twice_coriolis_is_skew(
    analytic: AnalyticPaperArm, mj_arm: RobotModel, rng: np.random.Generator
) -> None:
    """Ṁ − 2C is skew-symmetric, Ṁ by central differences along q̇."""
    for q, qd in random_states(mj_arm, rng):
        m_dot = (analytic.mass_matrix(q + FD_STEP * qd) - analytic.mass_matrix(q - FD_STEP * qd)) / (2 * FD_STEP)
        skew = m_dot - 2.0 * analytic.coriolis_matrix(q, qd)
        np.testing.assert_allclose(skew + skew.T, 0.0, atol=1e-7)


def test_gravity_is_gradient_of_potential(
    analytic: AnalyticPaperArm, mj_arm: RobotModel, rng: np.random.Generator
) -> None:
    """The gravity torque g = ∇U by finite differences, for the analytic and the MuJoCo model."""
    for q, _ in random_states(mj_arm, rng):
        assert_relative(central_difference(analytic.potential_energy, q), analytic.gravity(q), 1e-7)
        assert_relative(central_difference(mj_arm.potential_energy, q), mj_arm.gravity(q), 1e-7)


def test_mujoco_potential_equals_analytic(
    analytic: AnalyticPaperArm, mj_arm: RobotModel, rng: np.random.Generator
) -> None:
    """MuJoCo's potential (RobotModel and mj_energyPos, zero at joint 1) equals U, constant 0."""
    data = mujoco.MjData(mj_arm.mj_model)
    for q, _ in random_states(mj_arm, rng):
        u = analytic.potential_energy(q)
        assert mj_arm.potential_energy(q) == pytest.approx(u, rel=1e-12, abs=1e-12)
        data.qpos[:] = q
        mujoco.mj_kinematics(mj_arm.mj_model, data)
        mujoco.mj_energyPos(mj_arm.mj_model, data)
        assert data.energy[0] == pytest.approx(u, rel=1e-12, abs=1e-12)


# -- inverse kinematics ---------------------------------------------------------------------------
@pytest.mark.parametrize("elbow", [1, -1])
def test_inverse_kinematics_round_trip(analytic: AnalyticPaperArm, elbow: int, rng: np.random.Generator) -> None:
    """The map pose → IK (15) → pose is the identity (φ modulo 2π) over random reachable poses."""
    for _ in range(N_STATES):
        target = analytic.pose(rng.uniform(-np.pi, np.pi, 3))
        q = analytic.inverse_kinematics(*target, elbow=elbow)
        assert np.sign(math.sin(q[1])) == elbow
        pose = analytic.pose(q)
        np.testing.assert_allclose(pose[:2], target[:2], atol=1e-12)
        assert math.remainder(pose[2] - target[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        assert np.all(np.abs(q - analytic.centres) <= math.pi)


def test_inverse_kinematics_of_first_experiment_start(analytic: AnalyticPaperArm) -> None:
    """IK at (0.40, 0.25) m, φ = 135°, elbow + is ≈ [355.7°, 13.8°, 125.5°]."""
    q = analytic.inverse_kinematics(0.40, 0.25, math.radians(135.0), elbow=1)
    np.testing.assert_allclose(np.degrees(q), [355.7, 13.8, 125.5], atol=0.05)


def test_inverse_kinematics_out_of_reach(analytic: AnalyticPaperArm) -> None:
    """A wrist point beyond l1 + l2 raises InputError naming the pose and the reachable annulus."""
    message = (
        "pose (x=1.0 m, y=0.0 m, φ=0°) is out of reach: the wrist point (0.6866, 0) m "
        "is 0.6866 m from joint 1, outside [0, 0.6268] m"
    )
    with pytest.raises(InputError, match=re.escape(message)):
        analytic.inverse_kinematics(1.0, 0.0, 0.0)


def test_inverse_kinematics_rejects_bad_elbow(analytic: AnalyticPaperArm) -> None:
    """An elbow other than ±1 raises InputError."""
    with pytest.raises(InputError, match=re.escape("elbow must be +1 or -1, got 0")):
        analytic.inverse_kinematics(0.4, 0.25, 0.0, elbow=0)


# -- manipulability -------------------------------------------------------------------------------
def test_manipulability_matches_numeric(
    analytic: AnalyticPaperArm, mj_arm: RobotModel, rng: np.random.Generator
) -> None:
    """Closed-form w and ∇w equal sqrt(det(J Jᵀ)) of MuJoCo's J and its finite differences."""

    def numeric_w(q: np.ndarray) -> float:
        jac = mj_arm.jacobian(q)
        return math.sqrt(np.linalg.det(jac @ jac.T))

    for q, _ in random_states(mj_arm, rng):
        assert analytic.manipulability(q) == pytest.approx(numeric_w(q), rel=1e-9)
        assert_relative(analytic.manipulability_gradient(q), central_difference(numeric_w, q), 1e-6)


def test_manipulability_gradient_at_singularity_is_zero(analytic: AnalyticPaperArm) -> None:
    """At the stretched (singular) arm w = 0 and the returned subgradient is 0."""
    q = np.radians([270.0, 0.0, 0.0])
    assert analytic.manipulability(q) == 0.0
    np.testing.assert_array_equal(analytic.manipulability_gradient(q), np.zeros(3))


# -- jacobian derivatives -------------------------------------------------------------------------
@pytest.mark.parametrize(
    "build",
    [
        paper_arm,
        lambda: planar_chain(5),
        arm7,
        lambda: arm7(task=Pose()),
    ],
    ids=["paper_arm", "planar_5", "arm7_position", "arm7_pose"],
)
def test_jacobian_derivatives_match_finite_differences(
    build: Callable[[], RobotModel], rng: np.random.Generator
) -> None:
    """RobotModel.jacobian_derivatives equals central differences of the Jacobian."""
    robot = build()
    for q, _ in random_states(robot, rng, count=20):
        expected = central_difference(robot.jacobian, q)
        assert_relative(robot.jacobian_derivatives(q), expected, 1e-7)


# -- generated chains and arm7 --------------------------------------------------------------------
@pytest.mark.parametrize("n", [7, 15])
def test_planar_chain_builds(n: int) -> None:
    """An n-link chain has n hinge joints, finite torque limits and joint ranges."""
    robot = planar_chain(n)
    assert robot.n == n
    assert robot.joint_names == tuple(f"q{i + 1}" for i in range(n))
    assert np.all(np.isfinite(robot.torque_limits))
    assert np.all(robot.torque_limits > 0)
    assert np.all(np.isfinite(robot.lower))
    assert np.all(robot.lower < robot.upper)
    np.testing.assert_allclose(robot.position(np.zeros(n)), [1.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("n", [2, 7])
def test_planar_chain_torque_limits_hold_against_gravity(n: int) -> None:
    """Default torque limits exceed the static gravity torque of the horizontally stretched chain."""
    robot = planar_chain(n)
    assert np.all(np.abs(robot.gravity(np.zeros(n))) < robot.torque_limits)


def test_planar_chain_from_links_uses_them() -> None:
    """A chain built from explicit links carries their masses and lengths."""
    links = [LinkParameters(0.5, 2.0, 0.2, 0.05, 10.0, -1.0, 1.0), LinkParameters(0.3, 1.0, 0.1, 0.01, 5.0, -2.0, 2.0)]
    robot = planar_chain(links)
    np.testing.assert_array_equal(robot.mj_model.body_mass[1:], [2.0, 1.0])
    np.testing.assert_allclose(robot.position(np.zeros(2)), [0.8, 0.0], atol=1e-15)
    np.testing.assert_array_equal(robot.torque_limits, [10.0, 5.0])


def test_arm7_structure_and_home() -> None:
    """arm7 has 7 joints within limits at home, where its position and pose Jacobians have full rank."""
    robot = arm7()
    assert robot.n == 7
    assert robot.within_limits(ARM7_HOME)
    assert np.linalg.matrix_rank(robot.jacobian(ARM7_HOME)) == 3
    pose_jac = arm7(task=Pose()).jacobian(ARM7_HOME)
    singular = np.linalg.svd(pose_jac, compute_uv=False)
    assert singular[-1] > 0.1
    assert np.all(np.abs(robot.gravity(ARM7_HOME)) < robot.torque_limits)
    assert not robot.mj_model.jnt_limited.any()


def test_builtin_registry() -> None:
    """Every listed built-in name builds, planar_N for several N, with the given task."""
    assert builtin_robot_names() == ["arm7", "paper_arm", "planar_N"]
    assert builtin_robot("paper_arm").n == 3
    assert builtin_robot("arm7", task=Pose()).m == 6
    assert builtin_robot("planar_4").n == 4
    assert isinstance(builtin_robot("arm7").task, Position3D)


@pytest.mark.parametrize("name", ["ur5", "planar_1", "planar_", "planar_03"])
def test_builtin_registry_unknown_name(name: str) -> None:
    """An unknown built-in name raises ModelError listing the allowed names."""
    message = f"unknown built-in robot {name!r}; allowed: ['arm7', 'paper_arm', 'planar_N'] (planar_N with N ≥ 2 links)"
    with pytest.raises(ModelError, match=re.escape(message)):
        builtin_robot(name)


# -- error messages -------------------------------------------------------------------------------
_SLIDE_XML = """
<mujoco>
  <worldbody>
    <body name="cart">
      <joint name="rail" type="slide" axis="1 0 0"/>
      <geom type="box" size="0.1 0.1 0.1" mass="1"/>
      <site name="ee"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_missing_site_message() -> None:
    """A site absent from the MJCF raises ModelError listing the available sites."""
    message = "site 'tool' not found in the MJCF model; available sites: ['ee']"
    with pytest.raises(ModelError, match=re.escape(message)):
        RobotModel.from_xml(paper_arm_xml(), site="tool", task=PlanarPosition())


def test_missing_joint_message() -> None:
    """A joint absent from the MJCF raises ModelError listing the available joints."""
    message = "joint 'q9' not found in the MJCF model; available joints: ['q1', 'q2', 'q3']"
    with pytest.raises(ModelError, match=re.escape(message)):
        RobotModel.from_xml(paper_arm_xml(), site="ee", task=PlanarPosition(), joints=["q1", "q2", "q9"])


def test_non_hinge_joint_message() -> None:
    """A slide joint raises ModelError naming its type."""
    message = "joint 'rail' is of type 'slide'; only hinge joints are supported: name the arm's hinge joints"
    with pytest.raises(ModelError, match=re.escape(message)):
        RobotModel.from_xml(_SLIDE_XML, site="ee", task=Position3D())


def test_nonexistent_file_message(tmp_path: Path) -> None:
    """A missing MJCF file raises ModelError naming the path."""
    path = tmp_path / "missing.xml"
    with pytest.raises(ModelError, match=re.escape(f"MJCF file {str(path)!r} does not exist")):
        RobotModel.from_xml(path, site="ee", task=Position3D())


def test_bad_plane_message() -> None:
    """A planar task with a repeated axis raises InputError listing the allowed planes."""
    message = "planar task plane 'xx' is invalid; allowed: two distinct letters of 'xyz', e.g. 'xy', 'xz', 'yz'"
    with pytest.raises(InputError, match=re.escape(message)):
        PlanarPosition("xx")


def test_bad_link_parameters_message() -> None:
    """A non-positive link mass raises InputError naming the field."""
    with pytest.raises(InputError, match=re.escape("link mass must be finite and positive, got 0.0")):
        LinkParameters(0.3, 0.0, 0.1, 0.01, 1.0, -1.0, 1.0)


def test_analytic_rejects_bad_shape(analytic: AnalyticPaperArm) -> None:
    """A joint vector of the wrong shape raises InputError."""
    with pytest.raises(InputError, match=re.escape("q must be a finite vector of shape (3,)")):
        analytic.pose(np.zeros(4))


BRANCHING_XML = """
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body>
      <joint name="a" axis="0 0 1"/>
      <inertial pos="0.1 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
      <body pos="0.3 0 0">
        <joint name="b" axis="0 1 0"/>
        <inertial pos="0.1 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
        <site name="tip" pos="0.2 0.05 0.1"/>
      </body>
      <body pos="0.1 0.2 0">
        <joint name="side" axis="1 0 0"/>
        <inertial pos="0.1 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_jacobian_derivatives_ignore_joints_off_the_site_chain():
    """On a branching model, ∂J/∂q matches finite differences; the off-chain joint gives zeros."""
    robot = RobotModel.from_xml(BRANCHING_XML, "tip", Position3D())
    q = np.array([0.3, -0.5, 0.7])
    h = 1e-6
    fd = np.stack([(robot.jacobian(q + h * e) - robot.jacobian(q - h * e)) / (2 * h) for e in np.eye(3)])
    derivs = robot.jacobian_derivatives(q)
    assert np.abs(derivs - fd).max() < 1e-8
    assert np.all(derivs[2] == 0.0)
    assert np.all(derivs[:, :, 2] == 0.0)


# -- dynamics by one Newton-Euler pass --------------------------------------------------------------


ARMATURE_XML = """
<mujoco>
  <option gravity="0 -9.81 0"/>
  <worldbody>
    <body name="a"><joint name="j1" type="hinge" axis="0 0 1" armature="0.05"/>
      <geom type="capsule" fromto="0 0 0 .3 0 0" size=".02" mass="1"/>
      <body name="b" pos=".3 0 0"><joint name="j2" type="hinge" axis="0 0 1" armature="0.02"/>
        <geom type="capsule" fromto="0 0 0 .25 0 0" size=".02" mass=".7"/>
        <body name="c" pos=".25 0 0"><joint name="j3" type="hinge" axis="0 1 0"/>
          <geom type="capsule" fromto="0 0 0 .2 0 0" size=".02" mass=".4"/><site name="ee" pos=".2 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.mark.parametrize(
    "build",
    [
        paper_arm,
        arm7,
        lambda: planar_chain(7),
        lambda: RobotModel.from_xml(ARMATURE_XML, "ee", PlanarPosition()),
        lambda: RobotModel.from_xml(ARMATURE_XML, "ee", PlanarPosition(), joints=["j3", "j1", "j2"]),
    ],
    ids=["paper_arm", "arm7", "planar_7", "armature", "armature_reordered"],
)
def test_inverse_dynamics_equals_mass_matrix_times_acceleration_plus_bias(build):
    """One Newton-Euler pass gives M(q) q̈ + C(q, q̇) q̇ + g(q) to round-off, armature and joint order included."""
    robot = build()
    rng = np.random.default_rng(44)
    for _ in range(30):
        q, qd, qdd = rng.uniform(-2, 2, robot.n), rng.normal(size=robot.n), rng.normal(scale=5.0, size=robot.n)
        expected = robot.mass_matrix(q) @ qdd + robot.bias(q, qd)
        got = robot.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
