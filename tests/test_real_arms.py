"""Published arms (Menagerie UR5e and Kinova Gen3): tool frames, pose references, IK, continuous joints.

The Menagerie files drive their joints with position servos; the closed-loop runs here turn them
into gear-1 torque motors (same force range) in a copy built with ``mujoco.MjSpec``.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from redqp.compose.build import build
from redqp.config.loader import load_run_config
from redqp.config.schema import RunConfig
from redqp.controllers.velocity import ModelBasedVelocityController
from redqp.costs import CustomCost, JointLimitDistance, Manipulability
from redqp.errors import ConfigError, InputError, ModelError
from redqp.resolvers.pseudoinverse import PseudoinverseResolver
from redqp.resolvers.qp import PositionLimit, QPResolver
from redqp.robots import PlanarPosition, Pose, Position3D, RobotModel, arm7
from redqp.robots.inverse_kinematics import damped_least_squares_ik, wrap_into_ranges
from redqp.robots.toolframe import TOOL_SITE, ToolFrame, quat_from_rpy
from redqp.simulation.plant import Plant
from redqp.simulation.runner import simulate
from redqp.trajectories import Circle, Line
from redqp.trajectories.pose import ConstantOrientation, PoseTrajectory, SlerpOrientation

ROOT = Path(__file__).resolve().parents[1]
GEN3 = ROOT / "robots" / "menagerie" / "gen3_nomesh.xml"
UR5E = ROOT / "robots" / "menagerie" / "ur5e_nomesh.xml"
H = 1e-6  # finite-difference step


def _published(path: Path, tool: ToolFrame) -> RobotModel:
    """The arm file as published (position servos: the plant replaces them by torque inputs)."""
    return RobotModel.from_xml(path, tool, Pose(), name=path.stem)


def _pose_jacobian_fd(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """Central differences of the pose: ``(f(q + h e_i) ⊖ f(q − h e_i)) / 2h``, column by column."""
    cols = []
    for i in range(robot.n):
        dq = np.zeros(robot.n)
        dq[i] = H
        cols.append(robot.task.error(robot.position(q + dq), robot.position(q - dq)) / (2 * H))
    return np.column_stack(cols)


TOOLS = {
    "ur5e_body": (UR5E, ToolFrame(body="wrist_3_link")),
    "ur5e_body_offset": (UR5E, ToolFrame(body="wrist_3_link", offset=(0.01, -0.02, 0.15), offset_quat=(0.5,) * 4)),
    "gen3_site": (GEN3, ToolFrame(site="pinch_site")),
    "gen3_site_offset": (GEN3, ToolFrame(site="pinch_site", offset=(0.0, 0.03, 0.05))),
}


@pytest.mark.parametrize("case", sorted(TOOLS))
def test_tool_frame_jacobian_and_its_derivative_match_finite_differences(case: str) -> None:
    """``J = [Jp; Jr]`` is the derivative of the tool pose, and ``∂J/∂q`` that of ``J`` (1e-8)."""
    path, tool = TOOLS[case]
    robot = RobotModel.from_xml(path, tool, Pose())
    q = np.random.default_rng(3).uniform(-1.5, 1.5, robot.n)
    np.testing.assert_allclose(robot.jacobian(q), _pose_jacobian_fd(robot, q), atol=1e-8)
    eye = np.eye(robot.n)
    fd = np.stack([(robot.jacobian(q + H * eye[k]) - robot.jacobian(q - H * eye[k])) / (2 * H) for k in range(robot.n)])
    np.testing.assert_allclose(robot.jacobian_derivatives(q), fd, atol=1e-8)


def test_body_tool_frame_is_the_body_origin_moved_by_the_offset() -> None:
    """``p = p_body + R_body · offset`` and ``R = R_body · R(offset_quat)``, against MuJoCo's body pose."""
    offset, quat = np.array([0.01, -0.02, 0.15]), quat_from_rpy(np.radians([10.0, -20.0, 30.0]))
    robot = RobotModel.from_xml(
        UR5E, ToolFrame(body="wrist_3_link", offset=tuple(offset), offset_quat=tuple(quat)), Pose()
    )
    assert robot.site == TOOL_SITE
    q = np.array([0.3, -1.2, 1.0, -0.5, 0.7, 0.2])
    x = robot.position(q)
    data = robot.data
    body = robot.mj_model.body("wrist_3_link").id
    np.testing.assert_allclose(x[:3], data.xpos[body] + data.xmat[body].reshape(3, 3) @ offset, atol=1e-12)
    expected = np.empty(4)
    mujoco.mju_mulQuat(expected, data.xquat[body], quat)
    assert abs(abs(expected @ x[3:]) - 1.0) < 1e-12  # the same rotation (q and −q)


def test_roll_pitch_yaw_is_about_the_fixed_world_axes() -> None:
    """``quat_from_rpy`` gives ``R_z(yaw) R_y(pitch) R_x(roll)``."""
    r, p, y = 0.3, -0.4, 1.1
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, quat_from_rpy([r, p, y]))

    def rot(axis: int, a: float) -> np.ndarray:
        c, s = math.cos(a), math.sin(a)
        i, j = (axis + 1) % 3, (axis + 2) % 3  # cyclic, so that R_y has +sin at [0, 2]
        out = np.eye(3)
        out[i, i], out[i, j], out[j, i], out[j, j] = c, -s, s, c
        return out

    np.testing.assert_allclose(mat.reshape(3, 3), rot(2, y) @ rot(1, p) @ rot(0, r), atol=1e-15)


# -- pose references ----------------------------------------------------------------------------


def _angular_velocity_fd(quat_of_t, t: float) -> np.ndarray:
    """World angular velocity from quaternions: rotation vector of ``q(t+h) q(t−h)⁻¹`` over 2h."""
    local = np.empty(3)
    before = quat_of_t(t - H)
    mujoco.mju_subQuat(local, quat_of_t(t + H), before)
    world = np.empty(3)
    mujoco.mju_rotVecQuat(world, local, before)
    return world / (2 * H)


START = quat_from_rpy(np.radians([180.0, 0.0, 30.0]))
POSE_REFERENCES = {
    "circle_constant": PoseTrajectory(
        Circle([0.4, 0.1, 0.3], 0.05, 4.0, axes=([1, 0, 0], [0, 1, 1])), ConstantOrientation(START)
    ),
    "line_slerp_smooth": PoseTrajectory(
        Line([0.4, 0.0, 0.3], [0.3, 0.2, 0.5], 2.0, time_law="smooth"),
        SlerpOrientation(START, quat_from_rpy(np.radians([150.0, 40.0, -60.0])), 1.5, law="smooth"),
    ),
    "line_slerp_constant": PoseTrajectory(
        Line([0.4, 0.0, 0.3], [0.3, 0.2, 0.5], 2.0),
        SlerpOrientation(START, quat_from_rpy(np.radians([0.0, 90.0, 0.0])), 1.0, start_time=0.2, law="constant"),
    ),
}


@pytest.mark.parametrize("case", sorted(POSE_REFERENCES))
def test_pose_reference_velocity_is_the_derivative_of_the_pose(case: str) -> None:
    """``ṗ_d`` and ``ω_d`` (world frame) equal finite differences of ``p_d`` and ``q_d`` (1e-7)."""
    ref = POSE_REFERENCES[case]
    assert (ref.dim, ref.velocity_dim) == (7, 6)
    for t in (0.1, 0.5, 0.9, 1.3, 1.9, 2.5):
        sample = ref.sample(t)
        assert abs(np.linalg.norm(sample.x_d[3:]) - 1.0) < 1e-12
        dp = (ref.sample(t + H).x_d[:3] - ref.sample(t - H).x_d[:3]) / (2 * H)
        np.testing.assert_allclose(sample.xd_dot[:3], dp, atol=1e-7)
        np.testing.assert_allclose(
            sample.xd_dot[3:], _angular_velocity_fd(lambda s: ref.sample(s).x_d[3:], t), atol=1e-7
        )


def test_slerp_reaches_its_end_and_rests_there() -> None:
    end = quat_from_rpy(np.radians([150.0, 40.0, -60.0]))
    slerp = SlerpOrientation(START, end, 1.5)
    quat, omega = slerp.sample(1.5)
    assert abs(abs(quat @ end) - 1.0) < 1e-12
    np.testing.assert_array_equal(omega, np.zeros(3))
    np.testing.assert_allclose(slerp.sample(0.0)[0], START, atol=1e-15)


def test_pose_error_derivative_is_minus_the_jacobian_at_zero_error() -> None:
    """``d/dt x̃(x_d, f(q + t v))`` at ``x_d = f(q)`` is ``−J v``: the log map's Jacobian is I at zero error.

    Away from zero it is ``I + O(‖ω‖)``: the error here, 0.01 rad away, is within 2 % of ``−J v``.
    """
    robot = RobotModel.from_xml(GEN3, "pinch_site", Pose())
    q = robot.keyframe("home")
    v = np.random.default_rng(1).normal(size=robot.n)
    x_d = robot.position(q)
    de = (robot.task.error(x_d, robot.position(q + H * v)) - robot.task.error(x_d, robot.position(q - H * v))) / (2 * H)
    np.testing.assert_allclose(de, -robot.jacobian(q) @ v, atol=1e-8)
    near = robot.position(q + 0.01 * np.random.default_rng(2).normal(size=robot.n))
    de = (robot.task.error(near, robot.position(q + H * v)) - robot.task.error(near, robot.position(q - H * v))) / (
        2 * H
    )
    jv = robot.jacobian(q) @ v
    assert np.linalg.norm(de + jv) < 0.02 * np.linalg.norm(jv)


def _orientation_and_position_errors(trace, robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    after = trace["t"] >= trace.tracking_start + 1.0
    errors = np.array([robot.task.error(xd, x) for xd, x in zip(trace["x_d"][after], trace["x"][after], strict=True)])
    return np.linalg.norm(errors[:, 3:], axis=1), np.linalg.norm(errors[:, :3], axis=1)


@pytest.mark.slow
def test_gen3_tracks_a_pose_circle_with_one_redundant_dof_and_a_manipulability_secondary() -> None:
    """6-D task on the 7-dof Gen3 with α·∇w in its one-dimensional null space: tracks and obeys α.

    ``w`` is the manipulability of the position Jacobian. After 1 s the orientation error is
    ≤ 1e-4 rad and the position error ≤ 1e-4 m for every α; the self-motion moves ``w`` the way α
    asks (α > 0 up, α < 0 down).
    """
    robot = _published(GEN3, ToolFrame(site="pinch_site"))
    position = RobotModel(robot.mj_model, robot.site, Position3D(), name="gen3_position")
    w = Manipulability()
    cost = CustomCost(lambda q: w.value(position, q), lambda q: w.gradient(position, q), "manipulability_p", "m^3")
    seed = robot.keyframe("home")
    circle = Circle(robot.position(seed)[:3] + np.array([0.0, -0.08, 0.0]), 0.08, 4.0, axes=([0, 1, 0], [0, 0, 1]))
    reference = PoseTrajectory(circle, ConstantOrientation(robot.position(seed)[3:]))
    q0 = damped_least_squares_ik(robot, reference.sample(0.0).x_d, seed)
    finals = {}
    for alpha in (-20.0, 0.0, 100.0):
        resolver = PseudoinverseResolver(robot, 35.0, alpha, cost if alpha else None)
        inner = ModelBasedVelocityController(robot, robot.n, 20.0)
        plant = Plant(_published(GEN3, ToolFrame(site="pinch_site")), timestep=1e-3)
        trace = simulate(plant, robot, resolver, inner, reference, q0, 3.0, cost=cost)
        assert trace.status == "ok"
        rot_err, pos_err = _orientation_and_position_errors(trace, robot)
        assert rot_err.max() <= 1e-4
        assert pos_err.max() <= 1e-4
        finals[alpha] = trace["cost"][trace.length - 1]
    assert finals[100.0] > finals[0.0] > finals[-20.0]


@pytest.mark.slow
@pytest.mark.parametrize("method", ["qp", "mink"])
def test_pose_circle_runs_with_the_qp_and_mink_outer_loops(method: str) -> None:
    """Every outer loop takes the 6-D pose command: the Gen3 tracks the circle to ≤ 1e-3 after 0.5 s."""
    robot = _published(GEN3, ToolFrame(site="pinch_site"))
    seed = robot.keyframe("home")
    circle = Circle(robot.position(seed)[:3] + np.array([0.0, -0.08, 0.0]), 0.08, 4.0, axes=([0, 1, 0], [0, 0, 1]))
    reference = PoseTrajectory(circle, ConstantOrientation(robot.position(seed)[3:]))
    q0 = damped_least_squares_ik(robot, reference.sample(0.0).x_d, seed)
    if method == "qp":
        resolver = QPResolver(robot, formulation="qp", gain=35.0, limits=[PositionLimit()], control_period=1e-3)
    else:
        from redqp.resolvers.mink_peer import MinkResolver

        resolver = MinkResolver(robot, gain=35.0, control_period=1e-3, configuration_limit_gain=0.95)
    inner = ModelBasedVelocityController(robot, robot.n, 20.0)
    trace = simulate(
        Plant(_published(GEN3, ToolFrame(site="pinch_site")), timestep=1e-3), robot, resolver, inner, reference, q0, 1.0
    )
    assert trace.status == "ok"
    assert trace["error_norm"][trace["t"] >= 0.5].max() < 1e-3


# -- configuration: IK, keyframes, continuous joints ------------------------------------------------


def _ik_cases() -> list[tuple[str, RobotModel, str | None]]:
    cases: list[tuple[str, RobotModel, str | None]] = []
    for path, site in (
        (GEN3, ToolFrame(site="pinch_site")),
        (UR5E, ToolFrame(body="wrist_3_link", offset=(0, 0.1, 0))),
    ):
        robot = RobotModel.from_xml(path, site, Position3D())
        names = [robot.mj_model.key(k).name for k in range(robot.mj_model.nkey)]
        cases += [(f"{robot.name}/{name}", robot, name) for name in [*names, None]]
    cases.append(("arm7/zero", arm7(), None))
    return cases


@pytest.mark.parametrize(("robot", "keyframe"), [c[1:] for c in _ik_cases()], ids=[c[0] for c in _ik_cases()])
def test_ik_stays_inside_the_ranges_and_wraps_continuous_joints(robot: RobotModel, keyframe: str | None) -> None:
    """From every keyframe and from zero: the point is reached inside the ranges, continuous joints in (−π, π]."""
    seed = np.zeros(robot.n) if keyframe is None else robot.keyframe(keyframe)
    bent = np.where(np.arange(robot.n) % 2 == 1, 1.0, 0.3)  # a point well inside the workspace
    start = seed if keyframe is not None else bent
    target = robot.position(start) + np.array([0.06, -0.05, 0.04])
    q = damped_least_squares_ik(robot, target, seed)
    np.testing.assert_allclose(robot.position(q), target, atol=1e-9)
    assert robot.within_limits(q)
    free = ~np.isfinite(robot.lower)
    assert np.all((q[free] > -math.pi) & (q[free] <= math.pi))


def test_arm7_ik_from_the_zero_seed_no_longer_leaves_the_ranges() -> None:
    """The start of the arm7 circle: the old iteration ended at q4 = 636.5°; now inside ±125°."""
    robot = arm7()
    target = Circle([0.5, 0.0, 0.45], 0.1, 5.0, axes=([0, 1, 0], [0, 0, 1])).sample(0.0).x_d
    q = damped_least_squares_ik(robot, target, np.zeros(7))
    assert robot.within_limits(q)
    np.testing.assert_allclose(robot.position(q), target, atol=1e-9)


def test_ik_fails_when_the_point_is_reachable_only_outside_the_ranges() -> None:
    """Arm7 with its elbow limited to [0°, 1°] cannot bend to a near point: InputError, iterate inside."""
    robot = arm7()
    robot.mj_model.jnt_range[robot.joint_ids[3]] = np.radians([0.0, 1.0])
    robot = RobotModel(robot.mj_model, robot.site, robot.task, robot.joint_names, robot.name)
    with pytest.raises(InputError, match=r"^inverse kinematics did not reach the start point \[0\.2, 0\.0, 0\.6\]"):
        damped_least_squares_ik(robot, np.array([0.2, 0.0, 0.6]), np.zeros(7))


def test_wrap_maps_equivalent_angles_into_the_ranges() -> None:
    robot = RobotModel.from_xml(GEN3, "pinch_site", Position3D())  # joints 1, 3, 5, 7 continuous
    q = np.array([3 * math.pi, 2.0 + 2 * math.pi, -math.pi, -2.0 - 4 * math.pi, 7.0, 2.5, -math.pi + 1e-3])
    out = wrap_into_ranges(robot, q)
    np.testing.assert_allclose(out, [math.pi, 2.0, math.pi, -2.0, 7.0 - 2 * math.pi, 2.5, -math.pi + 1e-3], atol=1e-12)
    np.testing.assert_allclose(robot.position(out), robot.position(q), atol=1e-12)


def test_continuous_joints_have_no_limit_and_no_joint_limit_term() -> None:
    """Gen3: no violation at any angle of a continuous joint; the cost ignores those joints."""
    robot = RobotModel.from_xml(GEN3, "pinch_site", Pose())
    free = np.array([True, False, True, False, True, False, True])
    np.testing.assert_array_equal(~np.isfinite(robot.lower), free)
    q = np.where(free, 40.0, 0.5)
    assert robot.limit_violation(q) == 0.0
    cost = JointLimitDistance()
    grad = cost.gradient(robot, q)
    np.testing.assert_array_equal(grad[free], 0.0)
    span = robot.upper[~free] - robot.lower[~free]
    assert cost.value(robot, q) == pytest.approx(np.sum((0.5 / span) ** 2) / (2 * 3), rel=1e-14)


def test_qp_position_limit_bounds_only_the_ranged_joints() -> None:
    """PositionLimit on the Gen3: finite bounds for the ranged joints, none for the continuous ones."""
    robot = RobotModel.from_xml(GEN3, "pinch_site", Pose())
    q = robot.keyframe("home")
    bounds = PositionLimit().evaluate(robot, q, np.zeros(robot.n), 1e-3)
    free = ~np.isfinite(robot.lower)
    assert np.all(np.isinf(bounds.lb[free]))
    assert np.all(np.isinf(bounds.ub[free]))
    assert np.all(np.isfinite(bounds.lb[~free]))
    assert np.all(np.isfinite(bounds.ub[~free]))


def _gen3_config(path: Path, **initial: object) -> RunConfig:
    return RunConfig.model_validate(
        {
            "robot": {"mjcf": str(path), "site": "pinch_site", "task": "pose"},
            "plant": {"timestep": 0.001},
            "trajectory": {
                "type": "fixed",
                "point": [0.4, 0.0, 0.4],
                "orientation": {"type": "constant", "rpy_deg": [180, 0, 90]},
            },
            "initial": initial,
            "duration": 2.0,
        }
    )


def test_keyframes_as_start_and_as_ik_seed() -> None:
    setup = build(_gen3_config(GEN3, keyframe="retract"))
    np.testing.assert_array_equal(setup.q0, setup.robot.keyframe("retract"))
    setup = build(_gen3_config(GEN3, ik={"seed_keyframe": "home"}))
    x = setup.robot.position(setup.q0)
    assert np.linalg.norm(setup.robot.task.error(setup.trajectory.sample(0.0).x_d, x)) < 1e-10
    assert setup.robot.within_limits(setup.q0)


def test_unknown_keyframe_lists_the_available_ones() -> None:
    with pytest.raises(InputError) as info:
        build(_gen3_config(GEN3, keyframe="park"))
    assert (
        str(info.value)
        == "initial.keyframe: robot 'gen3_nomesh' has no keyframe 'park'; available keyframes: ['home', 'retract']"
    )


def test_pose_orientation_defaults_to_the_one_at_q0() -> None:
    """No ``orientation``: the reference keeps the tool orientation of ``q0``."""
    data = _gen3_config(GEN3, keyframe="home").model_dump()
    data["trajectory"] = {"type": "circle", "center": [0.4, 0.0, 0.4], "radius": 0.05, "period": 4.0}
    setup = build(RunConfig.model_validate(data))
    ref = setup.trajectory.sample(1.0)
    np.testing.assert_allclose(ref.x_d[3:], setup.robot.position(setup.q0)[3:], atol=1e-15)
    assert ref.xd_dot.shape == (6,)
    assert setup.simulate(duration=0.2).status == "ok"  # the built run drives the 7 joints


# -- URDF -----------------------------------------------------------------------------------------

_URDF = """<robot name="two_link">
  <link name="base"><inertial><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="upper"><inertial><origin xyz="0.25 0 0"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>{mesh}</link>
  <link name="lower"><inertial><origin xyz="0.2 0 0"/><mass value="0.5"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="shoulder" type="continuous"><parent link="base"/><child link="upper"/><axis xyz="0 0 1"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="lower"/><origin xyz="0.5 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="10" velocity="1"/></joint>
</robot>
"""


def test_urdf_loads_with_its_ranges_and_a_body_tool_frame(tmp_path: Path) -> None:
    path = tmp_path / "two_link.urdf"
    path.write_text(_URDF.format(mesh=""))
    robot = RobotModel.from_xml(path, ToolFrame(body="lower", offset=(0.4, 0.0, 0.0)), PlanarPosition("xy"))
    assert (robot.name, robot.joint_names) == ("two_link", ("shoulder", "elbow"))
    np.testing.assert_array_equal(robot.lower, [-np.inf, -2.0])
    np.testing.assert_array_equal(robot.upper, [np.inf, 2.0])
    np.testing.assert_allclose(robot.position(np.array([math.pi / 2, -math.pi / 2])), [0.4, 0.5], atol=1e-12)
    np.testing.assert_allclose(robot.mass_matrix(np.zeros(2))[1, 1], 0.01 + 0.5 * 0.2**2, rtol=1e-12)


def test_urdf_with_a_missing_mesh_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "two_link.urdf"
    path.write_text(
        _URDF.format(mesh='<collision><geometry><mesh filename="meshes/upper.stl"/></geometry></collision>')
    )
    with pytest.raises(
        ModelError, match=r"^URDF could not be compiled: missing mesh or asset file 'meshes/upper\.stl'"
    ):
        RobotModel.from_xml(path, ToolFrame(body="lower"), PlanarPosition("xy"))


def _stl_tetrahedron(path: Path) -> None:
    """A binary STL of a 5 cm tetrahedron (4 vertices, 4 faces) at ``path``."""
    vertices = np.array([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0], [0, 0, 0.05]], dtype="<f4")
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as out:
        out.write(b"\0" * 80 + np.uint32(len(faces)).tobytes())
        for face in faces:
            out.write(np.zeros(3, dtype="<f4").tobytes() + vertices[list(face)].tobytes() + b"\0\0")


_PACKAGE_MESH = '<collision><geometry><mesh filename="package://two_link/meshes/upper.stl"/></geometry></collision>'


def test_urdf_package_paths_resolve_from_the_files_own_package(tmp_path: Path) -> None:
    """A URDF in a ROS package (``src/two_link/urdf/``) finds ``package://two_link/...`` two levels up."""
    package = tmp_path / "ws" / "src" / "two_link"
    _stl_tetrahedron(package / "meshes" / "upper.stl")
    urdf = package / "urdf" / "two_link.urdf"
    urdf.parent.mkdir()
    urdf.write_text(_URDF.format(mesh=_PACKAGE_MESH))
    robot = RobotModel.from_xml(urdf, ToolFrame(body="lower"), PlanarPosition("xy"))
    assert (robot.mj_model.nmesh, int(robot.mj_model.mesh_vertnum[0])) == (1, 4)


def test_urdf_package_paths_outside_their_package_need_package_dirs(tmp_path: Path) -> None:
    """Copied out of its package the URDF fails naming robot.package_dirs; the key given, the run builds."""
    _stl_tetrahedron(tmp_path / "ws" / "src" / "two_link" / "meshes" / "upper.stl")
    (tmp_path / "robot").mkdir()
    urdf = tmp_path / "robot" / "two_link.urdf"
    urdf.write_text(_URDF.format(mesh=_PACKAGE_MESH))
    with pytest.raises(ModelError) as info:
        RobotModel.from_xml(urdf, ToolFrame(body="lower"), PlanarPosition("xy"))
    assert str(info.value) == (
        "'package://two_link/meshes/upper.stl' not found: no folder 'two_link' (the package) holding it in the "
        "file's folder or its parents; allowed: robot.package_dirs: [FOLDER, ...] naming folders that contain "
        "two_link/ (or are it)"
    )
    config = tmp_path / "robot" / "run.yaml"
    config.write_text(
        "robot: {mjcf: two_link.urdf, body: lower, task: planar, package_dirs: [../ws/src]}\n"
        "trajectory: {type: fixed, point: [0.5, 0.3]}\ninitial: {q_deg: [10, 20]}\n"
        "duration: 0.1\ntransient: 0\ncontrol_period: 0.002\n"
    )
    setup = build(load_run_config(config))
    assert int(setup.robot.mj_model.mesh_vertnum[0]) == 4
    config.write_text(config.read_text().replace("../ws/src", "../ws/nothere"))
    with pytest.raises(ConfigError, match=r"robot\.package_dirs\[0\]: '.*/ws/nothere' is not a folder"):
        load_run_config(config)
