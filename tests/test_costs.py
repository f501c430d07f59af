"""Secondary costs: gradients against finite differences, the paper's closed forms, and bad input."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pytest

from redqp.costs import (
    COST_NAMES,
    Cost,
    CustomCost,
    JointLimitDistance,
    Manipulability,
    PlanarManipulability3,
    PotentialEnergy,
    cost_from_name,
)
from redqp.errors import InputError
from redqp.robots import (
    AnalyticPaperArm,
    PaperArmParameters,
    PlanarPosition,
    Pose,
    Position3D,
    RobotModel,
    arm7,
    paper_arm,
    planar_chain,
)

# -- robots -------------------------------------------------------------------------------------

PAPER = PaperArmParameters()  # the reconstructed parameters, docs/reconstruction.md
L_PAPER = PAPER.lengths[0]

# A 7-dof chain with offset joints, a tilted axis and rotated body frames: geometry the regular
# arm7 (axes exactly z / y, all offsets on the axis) does not exercise.
SKEWED_ARM7_XML = """
<mujoco model="skewed_arm7">
  <compiler angle="degree"/>
  <worldbody>
    <body name="b1" pos="0 0 0.1">
      <joint name="j1" axis="0 0 1" range="-170 170"/>
      <inertial pos="0 0 0.1" mass="3" diaginertia="0.02 0.02 0.01"/>
      <body name="b2" pos="0 0.05 0.2">
        <joint name="j2" axis="0 1 0" range="-120 120"/>
        <inertial pos="0.02 0 0.1" mass="2.5" diaginertia="0.02 0.02 0.01"/>
        <body name="b3" pos="0.03 0 0.3" euler="10 0 20">
          <joint name="j3" axis="0 0 1" range="-170 170"/>
          <inertial pos="0 0.01 0.1" mass="2" diaginertia="0.01 0.01 0.005"/>
          <body name="b4" pos="0.05 0 0.25">
            <joint name="j4" axis="1 1 0" range="-120 120"/>
            <inertial pos="0 0 0.1" mass="1.5" diaginertia="0.01 0.01 0.005"/>
            <body name="b5" pos="0 -0.04 0.2">
              <joint name="j5" axis="0 0 1" range="-170 170"/>
              <inertial pos="0 0 0.08" mass="1" diaginertia="0.005 0.005 0.002"/>
              <body name="b6" pos="0.02 0 0.15">
                <joint name="j6" axis="0 1 0" range="-120 120"/>
                <inertial pos="0 0 0.05" mass="0.7" diaginertia="0.002 0.002 0.001"/>
                <body name="b7" pos="0 0 0.1">
                  <joint name="j7" axis="0 0 1" range="-170 170"/>
                  <inertial pos="0 0 0.03" mass="0.3" diaginertia="0.001 0.001 0.0005"/>
                  <site name="ee" pos="0.03 0.02 0.08"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

# A planar 3-link chain whose joints have no range.
UNLIMITED_XML = """
<mujoco model="unlimited">
  <option gravity="0 -9.81 0"/>
  <worldbody>
    <body name="l1">
      <joint name="j1" axis="0 0 1"/>
      <inertial pos="0.1 0 0" mass="1" diaginertia="1e-4 0.01 0.01"/>
      <body name="l2" pos="0.2 0 0">
        <joint name="j2" axis="0 0 1"/>
        <inertial pos="0.1 0 0" mass="1" diaginertia="1e-4 0.01 0.01"/>
        <body name="l3" pos="0.2 0 0">
          <joint name="j3" axis="0 0 1"/>
          <inertial pos="0.1 0 0" mass="1" diaginertia="1e-4 0.01 0.01"/>
          <site name="ee" pos="0.2 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

ROBOTS: dict[str, Callable[[], RobotModel]] = {
    "paper_arm": paper_arm,
    "planar_6": lambda: planar_chain(6),
    "arm7": arm7,
    "skewed_arm7": lambda: RobotModel.from_xml(SKEWED_ARM7_XML, "ee", Position3D(), name="skewed_arm7"),
}


@pytest.fixture(params=list(ROBOTS), scope="module")
def robot(request: pytest.FixtureRequest) -> RobotModel:
    return ROBOTS[request.param]()


# -- helpers ------------------------------------------------------------------------------------

N_STATES = 25
STEP = 1e-6
RTOL = 1e-6


def random_states(robot: RobotModel, seed: int = 0, count: int = N_STATES) -> list[np.ndarray]:
    """Seeded joint vectors strictly inside the robot's ranges."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.lower, robot.upper
    mid, half = 0.5 * (lo + hi), 0.45 * (hi - lo)
    return [rng.uniform(mid - half, mid + half) for _ in range(count)]


def central_difference(cost: Cost, robot: RobotModel, q: np.ndarray) -> np.ndarray:
    steps = STEP * np.eye(robot.n)
    return np.array([(cost.value(robot, q + e) - cost.value(robot, q - e)) / (2 * STEP) for e in steps])


def assert_vectors_close(actual: np.ndarray, desired: np.ndarray, rtol: float = RTOL) -> None:
    """``‖actual − desired‖∞ ≤ rtol ‖desired‖∞``: relative to the vector, so zero entries are fine."""
    assert np.shape(actual) == np.shape(desired)
    scale = max(float(np.max(np.abs(desired))), 1e-12)
    np.testing.assert_allclose(actual, desired, rtol=0.0, atol=rtol * scale)


def assert_gradient_matches(cost: Cost, robot: RobotModel, q: np.ndarray, rtol: float = RTOL) -> None:
    assert_vectors_close(cost.gradient(robot, q), central_difference(cost, robot, q), rtol)


# -- gradients against finite differences --------------------------------------------------------


@pytest.mark.parametrize("make_cost", [JointLimitDistance, PotentialEnergy, Manipulability], ids=COST_NAMES[:3])
def test_gradient_matches_central_differences(make_cost: Callable[[], Cost], robot: RobotModel) -> None:
    """Every cost's gradient equals central finite differences of its value at seeded states."""
    cost = make_cost()
    for q in random_states(robot):
        assert_gradient_matches(cost, robot, q)


def test_closed_form_manipulability_gradient_matches_central_differences() -> None:
    """The Cauchy–Binet closed form of docs/reconstruction.md §1 has the right derivatives."""
    robot = paper_arm()
    cost = PlanarManipulability3([L_PAPER] * 3)
    for q in random_states(robot, seed=1):
        assert_gradient_matches(cost, robot, q)


# -- joint limits ---------------------------------------------------------------------------------


def test_joint_limit_distance_is_minimal_at_mid_range(robot: RobotModel) -> None:
    """H = 0 with zero gradient at mid-range, H > 0 elsewhere, H = 1/8 with every joint at a limit."""
    cost = JointLimitDistance()
    mid = 0.5 * (robot.lower + robot.upper)
    assert cost.value(robot, mid) == 0.0
    np.testing.assert_array_equal(cost.gradient(robot, mid), np.zeros(robot.n))
    for q in random_states(robot, seed=2):
        assert cost.value(robot, q) > 0.0
    assert cost.value(robot, robot.upper) == pytest.approx(1 / 8)
    assert cost.value(robot, robot.lower) == pytest.approx(1 / 8)


def test_joint_limit_distance_matches_equation_4() -> None:
    """Explicit limits give eq. (4) term by term."""
    robot = paper_arm()
    lower, upper = np.array([-1.0, 0.0, 2.0]), np.array([1.0, 3.0, 2.5])
    cost = JointLimitDistance(lower, upper)
    q = np.array([0.5, 2.0, 2.1])
    expected = ((0.5 / 2) ** 2 + (0.5 / 3) ** 2 + (-0.15 / 0.5) ** 2) / 6
    assert cost.value(robot, q) == pytest.approx(expected, rel=1e-14)
    np.testing.assert_allclose(cost.gradient(robot, q), [0.5 / 12, 0.5 / 27, -0.15 / 0.75], rtol=1e-14)


def test_joint_limit_distance_uses_the_robot_ranges() -> None:
    """Without explicit limits, the MJCF ranges are the limits (paper arm: 180°..360°, ±150°)."""
    robot = paper_arm()
    lower, upper = JointLimitDistance().limits(robot)
    np.testing.assert_allclose(np.degrees(lower), [180, -150, -150])
    np.testing.assert_allclose(np.degrees(upper), [360, 150, 150])


@pytest.mark.parametrize(
    ("lower", "upper", "message"),
    [
        (
            [0.0, 0.0],
            [1.0],
            "joint_limits: given limits must be 1-D arrays of equal length, got lower (2,) and upper (1,)",
        ),
        (
            [[0.0]],
            [[1.0]],
            "joint_limits: given limits must be 1-D arrays of equal length, got lower (1, 1) and upper (1, 1)",
        ),
        (
            [0.0, -np.inf],
            [1.0, 1.0],
            "joint_limits: given limits must be finite, or (-inf, inf) for a joint without a range; "
            "violated at joints [1]",
        ),
        (
            [0.0, 1.0, 2.0],
            [1.0, 1.0, 1.0],
            "joint_limits: given limits need lower < upper; violated at joint indices [1, 2]",
        ),
    ],
)
def test_joint_limit_distance_rejects_bad_limits(lower: list, upper: list, message: str) -> None:
    """Malformed explicit limits raise InputError with a message saying what is wrong."""
    with pytest.raises(InputError) as info:
        JointLimitDistance(lower, upper)
    assert str(info.value) == message


def test_joint_limit_distance_needs_both_limits() -> None:
    with pytest.raises(InputError) as info:
        JointLimitDistance(lower=[0.0])
    assert str(info.value) == "joint_limits: give both 'lower' and 'upper', or neither to use the robot's joint ranges"


def test_joint_limit_distance_checks_the_number_of_joints() -> None:
    """Explicit limits for the wrong number of joints fail at evaluation, naming the robot."""
    cost = JointLimitDistance([0.0, 0.0], [1.0, 1.0])
    with pytest.raises(InputError) as info:
        cost.value(paper_arm(), np.zeros(3))
    assert str(info.value) == "joint_limits: 2 limits were given but robot 'paper_arm' has 3 joints"


def test_joint_limit_distance_needs_finite_robot_ranges() -> None:
    """A robot with unlimited joints cannot supply the limits; the message names the joints."""
    robot = RobotModel.from_xml(UNLIMITED_XML, "ee", PlanarPosition(), name="free")
    with pytest.raises(InputError) as info:
        JointLimitDistance().gradient(robot, np.zeros(3))
    assert str(info.value) == (
        "joint_limits: robot 'free' has no joint with a finite range (joints without one: ['j1', 'j2', 'j3']); "
        "the cost needs at least one"
    )


# -- potential energy -----------------------------------------------------------------------------


def test_potential_energy_matches_reconstructed_formula() -> None:
    """U(q) = g0 (β1 s1 + β2 s12 + β3 s123) and g = ∇U as printed in docs/reconstruction.md."""
    robot = paper_arm()
    p = PAPER
    (l1, l2, _), (m1, m2, m3), (lc1, lc2, lc3) = p.lengths, p.masses, p.coms
    b1, b2, b3 = m1 * lc1 + (m2 + m3) * l1, m2 * lc2 + m3 * l2, m3 * lc3
    cost = PotentialEnergy()
    for q in random_states(robot, seed=3):
        a1, a12, a123 = q[0], q[0] + q[1], q.sum()
        u = p.g0 * (b1 * np.sin(a1) + b2 * np.sin(a12) + b3 * np.sin(a123))
        g3 = p.g0 * b3 * np.cos(a123)
        g2 = p.g0 * b2 * np.cos(a12) + g3
        g = [p.g0 * b1 * np.cos(a1) + g2, g2, g3]
        assert cost.value(robot, q) == pytest.approx(u, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(cost.gradient(robot, q), g, rtol=1e-10, atol=1e-10)


def test_potential_energy_differences_equal_work_of_gravity(robot: RobotModel) -> None:
    """U(q_b) − U(q_a) = ∫ g(q)·dq along the straight joint-space segment (Gauss–Legendre, 16 nodes)."""
    cost = PotentialEnergy()
    nodes, weights = np.polynomial.legendre.leggauss(16)
    t, w = 0.5 * (nodes + 1), 0.5 * weights
    states = random_states(robot, seed=4, count=2 * 10)
    for qa, qb in zip(states[::2], states[1::2], strict=True):
        dq = qb - qa
        work = sum(wi * cost.gradient(robot, qa + ti * dq) @ dq for ti, wi in zip(t, w, strict=True))
        diff = cost.value(robot, qb) - cost.value(robot, qa)
        assert diff == pytest.approx(work, rel=1e-9, abs=1e-9)


def test_potential_energy_falls_when_the_arm_moves_down() -> None:
    """Lowering the arm lowers U: turning joint 1 clockwise from horizontal, and hanging straight down."""
    robot = paper_arm()
    cost = PotentialEnergy()
    horizontal = np.array([2 * np.pi, 0.0, 0.0])  # q1 = 360°: the arm along +x
    lowered = horizontal - np.array([0.3, 0.0, 0.0])
    assert robot.position(lowered)[1] < robot.position(horizontal)[1]
    assert cost.value(robot, lowered) < cost.value(robot, horizontal)
    # the gravity torque on joint 1 is positive: a counter-clockwise (raising) rotation costs energy
    assert cost.gradient(robot, horizontal)[0] > 0.0
    hanging = np.array([1.5 * np.pi, 0.0, 0.0])  # q1 = 270°: every link straight down, the minimum of U
    for q in random_states(robot, seed=5):
        assert cost.value(robot, hanging) < cost.value(robot, q)
    np.testing.assert_allclose(cost.gradient(robot, hanging), np.zeros(3), atol=1e-12)


def test_potential_energy_descent_step_lowers_energy(robot: RobotModel) -> None:
    """A small step along −∇U decreases U (the α < 0 direction of the resolvers)."""
    cost = PotentialEnergy()
    for q in random_states(robot, seed=6):
        g = cost.gradient(robot, q)
        assert cost.value(robot, q - 1e-4 * g / np.linalg.norm(g)) < cost.value(robot, q)


# -- manipulability -------------------------------------------------------------------------------


def test_manipulability_is_sqrt_det_j_jt(robot: RobotModel) -> None:
    """w(q) = sqrt(det(J Jᵀ)), eq. (6)."""
    cost = Manipulability()
    for q in random_states(robot, seed=7):
        jac = robot.jacobian(q)
        assert cost.value(robot, q) == pytest.approx(np.sqrt(np.linalg.det(jac @ jac.T)), rel=1e-10)


def test_manipulability_gradient_is_the_trace_formula(robot: RobotModel) -> None:
    """∂w/∂q_k = w tr((JJᵀ)⁻¹ ∂J/∂q_k Jᵀ), the formula of §1, away from singularities."""
    cost = Manipulability()
    for q in random_states(robot, seed=8):
        jac, d_jac = robot.jacobian(q), robot.jacobian_derivatives(q)
        inv = np.linalg.inv(jac @ jac.T)
        trace = [np.trace(inv @ d_jac[k] @ jac.T) for k in range(robot.n)]
        assert_vectors_close(cost.gradient(robot, q), cost.value(robot, q) * np.array(trace), rtol=1e-9)


def test_closed_form_manipulability_equals_general() -> None:
    """The Cauchy–Binet formulas of docs/reconstruction.md §1 agree with the SVD/∂J evaluation (paper arm)."""
    robot = paper_arm()
    general, closed = Manipulability(), PlanarManipulability3([L_PAPER] * 3)
    for q in random_states(robot, seed=9):
        assert closed.value(robot, q) == pytest.approx(general.value(robot, q), rel=1e-12)
        assert_vectors_close(closed.gradient(robot, q), general.gradient(robot, q), rtol=1e-9)


def test_closed_form_manipulability_equals_the_analytic_arm() -> None:
    """The cost and :class:`AnalyticPaperArm` implement the same closed form."""
    robot, arm = paper_arm(), AnalyticPaperArm(PAPER)
    closed = PlanarManipulability3(list(PAPER.lengths))
    for q in random_states(robot, seed=12):
        assert closed.value(robot, q) == pytest.approx(arm.manipulability(q), rel=1e-14)
        assert_vectors_close(closed.gradient(robot, q), arm.manipulability_gradient(q), rtol=1e-14)


@pytest.mark.parametrize("q2", [0.0, np.pi])
@pytest.mark.parametrize("cost", [Manipulability(), PlanarManipulability3([L_PAPER] * 3)], ids=repr)
def test_manipulability_vanishes_at_a_singularity_with_finite_gradient(cost: Cost, q2: float) -> None:
    """At [q2, q3] = [mπ, 0] (links aligned or folded) w = 0 and the gradient is the zero vector."""
    robot = paper_arm()
    q = np.array([1.5 * np.pi, q2, 0.0])
    assert cost.value(robot, q) < 1e-15
    np.testing.assert_array_equal(cost.gradient(robot, q), np.zeros(3))


def test_manipulability_of_an_aligned_chain_is_zero() -> None:
    """A straight n-link chain is singular: w = 0 with a finite (zero) gradient."""
    robot = planar_chain(6)
    q = np.zeros(robot.n)
    assert Manipulability().value(robot, q) < 1e-15
    np.testing.assert_array_equal(Manipulability().gradient(robot, q), np.zeros(robot.n))


@pytest.mark.parametrize("offset", [1e-3, 1e-5])
def test_manipulability_gradient_is_exact_near_a_singularity(offset: float) -> None:
    """Close to (not at) the aligned configuration the gradient is still the exact one."""
    robot = paper_arm()
    q = np.array([1.5 * np.pi, offset, -0.5 * offset])
    grad = Manipulability().gradient(robot, q)
    assert np.all(np.isfinite(grad))
    assert_vectors_close(grad, PlanarManipulability3([L_PAPER] * 3).gradient(robot, q), rtol=1e-7)
    step = 1e-3 * offset
    cost = Manipulability()
    fd = np.array([(cost.value(robot, q + step * e) - cost.value(robot, q - step * e)) / (2 * step) for e in np.eye(3)])
    assert_vectors_close(grad, fd, rtol=1e-5)


def test_manipulability_ascent_step_increases_w(robot: RobotModel) -> None:
    """A small step along ∇w increases w (the α > 0 direction)."""
    cost = Manipulability()
    for q in random_states(robot, seed=10):
        g = cost.gradient(robot, q)
        assert cost.value(robot, q + 1e-5 * g / np.linalg.norm(g)) > cost.value(robot, q)


GEN3 = Path(__file__).resolve().parents[1] / "robots" / "menagerie" / "gen3_nomesh.xml"


def _gen3_pose_states() -> tuple[RobotModel, list[np.ndarray]]:
    """The Gen3 pose task (6 x 7 Jacobian) and seeded states around its keyframe ``home``."""
    robot = RobotModel.from_xml(GEN3, "pinch_site", Pose())
    rng = np.random.default_rng(13)
    return robot, [robot.keyframe("home") + rng.uniform(-0.4, 0.4, robot.n) for _ in range(N_STATES)]


def test_manipulability_of_a_pose_task_is_sqrt_det_of_the_full_jacobian_with_its_exact_gradient() -> None:
    """Gen3 pose task: w = sqrt(det(J Jᵀ)) of the 6 x 7 [J_p; J_r], gradient = central differences."""
    robot, states = _gen3_pose_states()
    cost = Manipulability()
    for q in states:
        jac = robot.jacobian(q)
        assert jac.shape == (6, 7)
        assert cost.value(robot, q) == pytest.approx(np.sqrt(np.linalg.det(jac @ jac.T)), rel=1e-10)
        assert_gradient_matches(cost, robot, q)


def test_pose_manipulability_does_not_depend_on_the_tool_point() -> None:
    """Moving the tool 0.2 m along the last link leaves the pose w (J_p − [r]× J_r, det 1) unchanged.

    The position-task w of the same two tool points differs (by more than 10 %), so the test can fail.
    """
    robot, states = _gen3_pose_states()
    spec = mujoco.MjSpec.from_file(str(GEN3))
    spec.site("pinch_site").pos = spec.site("pinch_site").pos + np.array([0.05, -0.1, 0.15])
    moved = RobotModel(spec.compile(), "pinch_site", Pose())
    cost = Manipulability()
    for q in states:
        assert cost.value(moved, q) == pytest.approx(cost.value(robot, q), rel=1e-10)
    q = states[0]
    point, moved_point = (RobotModel(r.mj_model, r.site, Position3D()) for r in (robot, moved))
    assert abs(cost.value(moved_point, q) / cost.value(point, q) - 1.0) > 0.1


def test_closed_form_manipulability_needs_three_joints() -> None:
    with pytest.raises(InputError) as info:
        PlanarManipulability3([L_PAPER] * 3).value(planar_chain(6), np.zeros(6))
    assert str(info.value) == "manipulability: the closed form needs a 3-joint arm, robot 'planar_6' has 6"


@pytest.mark.parametrize("lengths", [[0.3, 0.3], [0.3, -0.3, 0.3], [0.3, np.nan, 0.3]])
def test_closed_form_manipulability_rejects_bad_lengths(lengths: list[float]) -> None:
    with pytest.raises(InputError) as info:
        PlanarManipulability3(lengths)
    assert str(info.value) == (
        f"manipulability: link_lengths must be three positive finite lengths [m], got {np.asarray(lengths).tolist()}"
    )


# -- custom costs ---------------------------------------------------------------------------------


def test_custom_cost_gradient_matches_central_differences(robot: RobotModel) -> None:
    """A well-formed custom pair passes the same finite-difference test as the built-in costs."""
    weights = np.arange(1.0, robot.n + 1)
    cost = CustomCost(lambda q: 0.5 * float(weights @ np.cos(q)), lambda q: -0.5 * weights * np.sin(q), name="cos")
    assert (cost.name, cost.unit) == ("cos", "1")
    for q in random_states(robot, seed=11):
        assert_gradient_matches(cost, robot, q)


def test_custom_cost_gets_a_copy_of_q() -> None:
    """A callable that modifies its argument cannot change the caller's q."""

    def grad(q: np.ndarray) -> np.ndarray:
        q[:] = 0.0
        return q

    q = np.array([1.0, 2.0, 3.0])
    CustomCost(lambda q: 0.0, grad).gradient(paper_arm(), q)
    np.testing.assert_array_equal(q, [1.0, 2.0, 3.0])


@pytest.mark.parametrize(
    ("value_fn", "message"),
    [
        (lambda q: q, "custom cost 'bad': value_fn must return a real scalar, got array([0., 0., 0.])"),
        (lambda q: "1.0", "custom cost 'bad': value_fn must return a real scalar, got array('1.0', dtype='<U3')"),
        (lambda q: np.inf, "custom cost 'bad': value_fn returned a non-finite value inf"),
    ],
    ids=["vector", "string", "infinite"],
)
def test_custom_cost_rejects_bad_values(value_fn: Callable[[np.ndarray], object], message: str) -> None:
    cost = CustomCost(value_fn, np.zeros_like, name="bad")
    with pytest.raises(InputError) as info:
        cost.value(paper_arm(), np.zeros(3))
    assert str(info.value) == message


@pytest.mark.parametrize(
    ("gradient_fn", "message"),
    [
        (
            lambda q: q[:2],
            "custom cost 'bad': gradient_fn must return a real array of shape (3,), got shape (2,) and dtype float64",
        ),
        (
            lambda q: 1.0,
            "custom cost 'bad': gradient_fn must return a real array of shape (3,), got shape () and dtype float64",
        ),
        (
            lambda q: q + 1j,
            "custom cost 'bad': gradient_fn must return a real array of shape (3,), "
            "got shape (3,) and dtype complex128",
        ),
        (
            lambda q: np.array([0.0, np.nan, 1.0]),
            "custom cost 'bad': gradient_fn returned non-finite entries [0.0, nan, 1.0]",
        ),
    ],
    ids=["short", "scalar", "complex", "nan"],
)
def test_custom_cost_rejects_bad_gradients(gradient_fn: Callable[[np.ndarray], object], message: str) -> None:
    cost = CustomCost(lambda q: 0.0, gradient_fn, name="bad")
    with pytest.raises(InputError) as info:
        cost.gradient(paper_arm(), np.zeros(3))
    assert str(info.value) == message


# -- factory --------------------------------------------------------------------------------------


def test_cost_from_name_builds_each_cost() -> None:
    robot = paper_arm()
    assert isinstance(cost_from_name("joint_limits", robot), JointLimitDistance)
    assert isinstance(cost_from_name("potential_energy", robot), PotentialEnergy)
    assert isinstance(cost_from_name("manipulability", robot), Manipulability)
    closed = cost_from_name("manipulability", robot, link_lengths=[L_PAPER] * 3)
    assert isinstance(closed, PlanarManipulability3)
    explicit = cost_from_name("joint_limits", lower=[-1.0, -1.0, -1.0], upper=[1.0, 1.0, 1.0])
    assert explicit.value(robot, np.ones(3)) == pytest.approx(1 / 8)
    for name in COST_NAMES:
        assert cost_from_name(name).name == name


def test_cost_from_name_rejects_unknown_names() -> None:
    with pytest.raises(InputError) as info:
        cost_from_name("manipulabilty")
    assert str(info.value) == "unknown cost 'manipulabilty'; allowed: " + ", ".join(map(repr, COST_NAMES))


def test_cost_from_name_rejects_unknown_parameters() -> None:
    with pytest.raises(InputError) as info:
        cost_from_name("potential_energy", alpha=1.0)
    assert str(info.value) == "unknown parameter(s) ['alpha'] for cost 'potential_energy'; allowed: []"


def test_cost_from_name_checks_the_robot_early() -> None:
    """Given a robot, an incompatible cost fails when built, not in the control loop."""
    with pytest.raises(InputError, match="2 limits were given"):
        cost_from_name("joint_limits", paper_arm(), lower=[0.0, 0.0], upper=[1.0, 1.0])


@pytest.mark.parametrize("name", COST_NAMES)
@pytest.mark.parametrize("arm", ["paper_arm", "arm7"])
def test_stacked_values_and_gradients_equal_the_single_ones(name: str, arm: str) -> None:
    """Every registered cost: Cost.values / gradients over a stack of configurations equal value / gradient one by one.

    (On the paper arm beside the post of the collision scenes, so that a cost of obstacles has some.)
    """
    from collision_scenes import scene_run
    from redqp.compose.build import build
    from redqp.robots import arm7

    robot = build(scene_run("pseudoinverse")).robot if arm == "paper_arm" else arm7()
    if name == "obstacle_distance" and arm == "arm7":
        pytest.skip("the built-in arm7 has no obstacles")
    cost = cost_from_name(name, robot)
    rng = np.random.default_rng(7)
    q = rng.uniform(0.5 * robot.lower, 0.5 * robot.upper, (5, robot.n))
    q[0] = 0.0 if arm == "arm7" else q[0]  # the stretched arm7 is singular: zero gradient there
    np.testing.assert_allclose(cost.values(robot, q), [cost.value(robot, row) for row in q], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(
        cost.gradients(robot, q), np.stack([cost.gradient(robot, row) for row in q]), rtol=1e-10, atol=1e-12
    )


def test_stacked_queries_reuse_a_configuration_and_follow_a_new_one() -> None:
    """Queries at the same q reuse its stages and Jacobians; at another q or stage they are recomputed, bit for bit."""
    from redqp.robots import arm7
    from redqp.robots.stacked import StackedQueries

    robot = arm7()
    rng = np.random.default_rng(11)
    q1, q2 = (rng.uniform(0.5 * robot.lower, 0.5 * robot.upper, (3, robot.n)) for _ in range(2))
    cached = StackedQueries(robot)
    for q in (q1, q1.copy(), q2, q1):
        fresh = StackedQueries(robot)
        jac, derivatives = cached.jacobians_and_derivatives(q)
        assert cached.jacobians(q) is jac  # formed once per configuration
        np.testing.assert_array_equal(jac, fresh.jacobians(q))
        np.testing.assert_array_equal(derivatives, fresh.jacobians_and_derivatives(q)[1])
        np.testing.assert_array_equal(cached.potential_energy(q), fresh.potential_energy(q))
        np.testing.assert_array_equal(cached.gravity(q), StackedQueries(robot).gravity(q))  # the velocity stage


def test_the_manipulability_unit_comes_from_the_task_space() -> None:
    """Manipulability has one metre per position row: m² planar, m³ spatial and pose; lengths × 2 → w × 2^k."""
    from redqp.costs.manipulability import manipulability_unit
    from redqp.robots.planar import LinkParameters, default_planar_links
    from redqp.robots.taskspace import PlanarPosition, Pose, Position3D

    assert [manipulability_unit(t) for t in (PlanarPosition(), Position3D(), Pose())] == ["m²", "m³", "m³"]
    assert Manipulability().unit_for(Pose()) == "m³"
    assert JointLimitDistance().unit_for(Pose()) == "1"
    links = default_planar_links(3)
    doubled = [
        LinkParameters(2 * k.length, k.mass, 2 * k.com, k.inertia, k.torque_limit, k.lower, k.upper) for k in links
    ]
    q = np.radians([20.0, 40.0, -30.0])
    ratio = Manipulability().value(planar_chain(doubled), q) / Manipulability().value(planar_chain(links), q)
    assert ratio == pytest.approx(2.0**PlanarPosition.position_rows, rel=1e-12)


@pytest.mark.parametrize(
    ("config", "unit"),
    [("src/redqp/experiments/paper_manipulability.yaml", "m²"), ("configs/gen3_pose.yaml", "m³")],
    ids=["planar", "pose"],
)
def test_a_run_records_the_manipulability_unit_of_its_task(config: str, unit: str) -> None:
    """The trace's cost unit (the report's axis label) is the task's: m² on the paper arm, m³ on the Gen3 pose."""
    from redqp.compose.build import run
    from redqp.config.loader import load_run_config

    path = Path(__file__).resolve().parents[1] / config
    settings = load_run_config(path).model_copy(update={"duration": 0.01, "transient": 0.0})
    assert run(settings, base_dir=path.parent).meta["cost_unit"] == unit


@pytest.mark.parametrize("name", COST_NAMES)
def test_every_registered_cost_is_what_its_spec_says(name: str) -> None:
    """The registry's facts of each cost hold for what the factory builds: its name and its parameters."""
    from collision_scenes import scene_run
    from redqp.compose.build import build
    from redqp.costs.factory import COSTS

    spec, robot = COSTS[name], build(scene_run("pseudoinverse")).robot
    cost = cost_from_name(name, robot)
    assert cost.name == name
    assert np.isfinite(cost.value(robot, np.zeros(robot.n)))
    with pytest.raises(InputError, match=re.escape(f"allowed: {list(spec.params)}")):
        cost_from_name(name, robot, no_such_parameter=1.0)
