"""The plant's torque drive for any MJCF arm, the file physics it keeps, and the inner loop's passive compensation."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from redqp.compose.build import build, run
from redqp.config.schema import RunConfig
from redqp.controllers.velocity import ModelBasedVelocityController
from redqp.errors import InputError
from redqp.resolvers.pseudoinverse import PseudoinverseResolver
from redqp.robots.drive import joint_drives
from redqp.robots.model import RobotModel
from redqp.robots.paper_arm import paper_arm
from redqp.robots.taskspace import PlanarPosition, Position3D
from redqp.simulation.plant import Plant
from redqp.simulation.runner import simulate
from redqp.trajectories import Circle

MENAGERIE = Path(__file__).resolve().parents[1] / "robots" / "menagerie"
UR5E = MENAGERIE / "ur5e_nomesh.xml"
GEN3 = MENAGERIE / "gen3_nomesh.xml"


def _two_link(actuators: str = "", option: str = "", joint_b: str = "") -> str:
    """Two links in gravity, joints of damping 1 N m s/rad; ``joint_b`` adds attributes to joint b."""
    return (
        f"<mujoco><compiler angle='radian'/><option timestep='0.002' {option}/><worldbody><body>"
        "<joint name='a' axis='0 0 1' damping='1'/>"
        "<geom type='capsule' fromto='0 0 0 0.5 0 0' size='0.04' mass='2'/>"
        f"<body pos='0.5 0 0'><joint name='b' axis='0 1 0' damping='1' armature='0.01' {joint_b}/>"
        "<geom type='capsule' fromto='0 0 0 0.4 0 0' size='0.03' mass='1'/><site name='ee' pos='0.4 0 0'/>"
        f"</body></body></worldbody><actuator>{actuators}</actuator></mujoco>"
    )


SERVO = "<position name='servo' joint='a' kp='50' kv='5' forcerange='-20 20'/>"


def _torques(k: int) -> np.ndarray:
    """A test command [N m] inside the servo's force range."""
    return np.array([3.0 * np.sin(k / 20.0), 2.0 * np.cos(k / 15.0)])


def test_plant_keeps_the_file_damping_and_does_not_simulate_the_servo() -> None:
    """The plant equals MuJoCo stepped by hand on the actuator-free file with the same joint torques."""
    q0 = np.array([0.3, -0.5])
    plant = Plant(RobotModel.from_xml(_two_link(SERVO), "ee", PlanarPosition()))
    plant.reset(q0)
    ref_model = mujoco.MjModel.from_xml_string(_two_link())  # same arm, damping, no actuator at all
    ref = mujoco.MjData(ref_model)
    ref.qpos[:] = q0
    servo_model = mujoco.MjModel.from_xml_string(_two_link(SERVO))  # the servo simulated, target 0
    servo = mujoco.MjData(servo_model)
    servo.qpos[:] = q0
    deviation = 0.0
    for k in range(500):
        tau = _torques(k)
        assert np.array_equal(plant.step(tau, 1), tau)
        ref.qfrc_applied[:] = tau
        mujoco.mj_step(ref_model, ref)
        servo.qfrc_applied[:] = tau
        mujoco.mj_step(servo_model, servo)
        q, qd = plant.measure()
        np.testing.assert_allclose(q, ref.qpos, rtol=0, atol=1e-12)
        np.testing.assert_allclose(qd, ref.qvel, rtol=0, atol=1e-12)
        deviation = max(deviation, abs(q[0] - servo.qpos[0]))
    assert plant.timestep == 0.002
    mujoco.mj_forward(plant.model, plant.data)  # the passive forces at the final state
    np.testing.assert_allclose(plant.data.qfrc_damper, -1.0 * plant.data.qvel, rtol=0, atol=1e-15)
    assert not plant.data.qfrc_actuator.any()
    assert deviation > 0.1  # with the servo acting, joint a would be pulled towards 0 [rad]


def test_drive_records_of_a_servo_and_an_unactuated_joint() -> None:
    """The servo is replaced with its force range; the bare joint gets an unbounded input; commands clip."""
    plant = Plant(RobotModel.from_xml(_two_link(SERVO), "ee", PlanarPosition()))
    assert [d.describe() for d in plant.drive] == [
        "a: replaced position servo 'servo' kp=50 kv=5; ±20 N m (forcerange)",
        "b: added torque input; unbounded (no forcerange or actuatorfrcrange)",
    ]
    np.testing.assert_array_equal(plant.torque_limits, [20.0, np.inf])
    np.testing.assert_array_equal(plant.robot.torque_limits, [20.0, np.inf])
    plant.reset(np.zeros(2))
    np.testing.assert_array_equal(plant.step(np.array([-100.0, 100.0]), 1), [-20.0, 100.0])
    np.testing.assert_array_equal(plant.data.qfrc_applied, [-20.0, 100.0])


@pytest.mark.parametrize(
    ("actuator", "joint_attrs", "expected"),
    [
        ("<motor name='m' joint='a' ctrlrange='-5 7'/>", "", "a: kept torque motor 'm'; [-5, 7] N m (ctrlrange)"),
        (
            "<motor name='m' joint='a' ctrlrange='-5 5' forcerange='-3 3'/>",
            "actuatorfrclimited='true' actuatorfrcrange='-2 4'",
            "a: kept torque motor 'm'; [-2, 3] N m (ctrlrange ∩ forcerange ∩ actuatorfrcrange)",
        ),
        (
            "<motor name='m' joint='a' gear='2' ctrlrange='-10 10'/>",
            "",
            "a: replaced geared motor 'm' gear=2; ±20 N m (ctrlrange)",
        ),
        (
            "<velocity name='v' joint='a' kv='8'/>",
            "",
            "a: replaced velocity servo 'v' kv=8; unbounded (no forcerange or actuatorfrcrange)",
        ),
        (
            "<position name='p' joint='a' kp='10' ctrlrange='-1 1'/>",
            "actuatorfrclimited='true' actuatorfrcrange='-6 6'",
            "a: replaced position servo 'p' kp=10 kv=0; ±6 N m (actuatorfrcrange)",
        ),
        (
            "<general name='g' joint='a' biastype='affine' gainprm='4' biasprm='1 -2 0' gear='-2' forcerange='-1 3'/>",
            "",
            "a: replaced affine servo 'g' gain=4 bias=(1, -2, 0) gear=-2; [-6, 2] N m (forcerange)",
        ),
        (
            "<intvelocity name='i' joint='a' kp='10' actrange='-1 1'/>",
            "",
            "a: replaced actuator 'i' gaintype=fixed biastype=affine dyntype=integrator; "
            "unbounded (no forcerange or actuatorfrcrange)",
        ),
    ],
)
def test_each_kind_of_actuator_is_recorded_with_its_torque_range(
    actuator: str, joint_attrs: str, expected: str
) -> None:
    """Kept motors are clamped like MuJoCo clamps them; replaced actuators keep gear × forcerange."""
    xml = _two_link(actuator).replace(
        "<joint name='a' axis='0 0 1' damping='1'/>", f"<joint name='a' axis='0 0 1' {joint_attrs}/>"
    )
    model = mujoco.MjModel.from_xml_string(xml)
    assert joint_drives(model, [0, 1], ["a", "b"])[0].describe() == expected


def test_the_paper_arm_keeps_its_torque_motors() -> None:
    """The built-in arms are driven as before: gear-1 motors bounded by their ctrlrange."""
    plant = Plant(paper_arm())
    assert {d.action for d in plant.drive} == {"kept torque motor"}
    assert {d.source for d in plant.drive} == {"ctrlrange"}
    np.testing.assert_array_equal(plant.torque_limits, paper_arm().torque_limits)


@pytest.mark.parametrize(
    ("path", "kp", "kv", "limits"),
    [
        (UR5E, [3500] * 3 + [3000] * 3, [0] * 6, [150.0] * 3 + [28.0] * 3),
        (GEN3, [2000] * 4 + [500] * 3, [100] * 4 + [50] * 3, [105.0] * 4 + [52.0] * 3),
    ],
    ids=["ur5e", "gen3"],
)
def test_menagerie_servos_are_replaced_with_their_force_ranges(
    path: Path, kp: list[int], kv: list[int], limits: list[float]
) -> None:
    """Every joint of the published UR5e and Gen3 has its position servo replaced by a torque input."""
    model = mujoco.MjModel.from_xml_path(str(path))
    names = [model.joint(j).name for j in range(model.njnt)]
    drives = joint_drives(model, list(range(model.njnt)), names)
    assert [d.action for d in drives] == ["replaced position servo"] * model.njnt
    assert [d.detail for d in drives] == [f"kp={p} kv={v}" for p, v in zip(kp, kv, strict=True)]
    assert {d.source for d in drives} == {"forcerange"}
    np.testing.assert_array_equal([d.limit for d in drives], limits)
    np.testing.assert_array_equal([d.lower for d in drives], -np.array(limits))


def test_robot_torque_limits_follow_the_drive_rule() -> None:
    """RobotModel.torque_limits of the Gen3 are its servos' force ranges, not their (angle) ctrlranges."""
    robot = RobotModel.from_xml(GEN3, "pinch_site", Position3D())
    np.testing.assert_array_equal(robot.torque_limits, [105.0] * 4 + [52.0] * 3)


@pytest.mark.parametrize("integrator", ["RK4", "Euler", "implicitfast"])
def test_inner_loop_compensates_damping_and_springs(integrator: str) -> None:
    """τ(passive) − τ(no passive) = D q̇ + k (q − q_ref), plus h D a where the integrator damps implicitly."""
    xml = _two_link(option=f"integrator='{integrator}'", joint_b="stiffness='4' springref='0.3'")
    robot = RobotModel.from_xml(xml, "ee", PlanarPosition())
    q, qd, v_d = np.array([0.2, -0.7]), np.array([0.5, -1.5]), np.array([0.1, 0.4])
    kv = 20.0
    with_passive = ModelBasedVelocityController(robot, 2, kv, 0.002).torque(q, qd, v_d)
    without = ModelBasedVelocityController(robot, 2, kv, 0.002, passive=False).torque(q, qd, v_d)
    expected = 1.0 * qd + np.array([0.0, 4.0 * (q[1] - 0.3)])
    if integrator != "RK4":
        expected += 0.002 * 1.0 * kv * (v_d - qd)  # h D a, a = Kv (v_d − q̇) at the first call
    np.testing.assert_allclose(with_passive - without, expected, rtol=0, atol=1e-12)


def test_perturbed_inner_model_keeps_the_file_damping(tmp_path: Path) -> None:
    """inner.model perturbed still has the file's damping, so inner.passive changes its torque."""
    path = _ur5e_with_site(tmp_path)
    q, qd, v = np.radians(HOME_DEG), np.full(6, 0.1), np.full(6, 0.2)
    torques = [
        build(
            _ur5e_config(path, inner={"model": "perturbed", "perturbation": {"mass": 0.1}, "passive": p})
        ).inner.torque(q, qd, v)
        for p in (True, False)
    ]
    damping = np.array([200.0] * 3 + [15.0] * 3)
    np.testing.assert_allclose(torques[0] - torques[1], damping * qd + 0.002 * damping * 20.0 * (v - qd), atol=1e-9)


# -- MJCF files through the config ------------------------------------------------------------------
HOME_DEG = list(np.degrees([-1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]))


def _ur5e_with_site(tmp_path: Path) -> Path:
    """The UR5e file with a site ``tool`` at the origin of ``wrist_3_link`` (the file itself has none)."""
    spec = mujoco.MjSpec.from_file(str(UR5E))
    spec.body("wrist_3_link").add_site(name="tool")
    path = tmp_path / "ur5e_tool.xml"
    path.write_text(spec.to_xml())
    return path


def _ur5e_config(path: Path, **settings: Any) -> RunConfig:
    data: dict[str, Any] = {
        "robot": {"mjcf": str(path), "site": "tool", "task": "position", "builtin": None},
        "trajectory": {"type": "fixed", "point": [0.1, 0.2, 0.3]},
        "initial": {"q_deg": HOME_DEG},
        "duration": 0.02,
        "transient": 0.0,
        "control_period": 0.002,
    }
    data.update(settings)
    return RunConfig.model_validate(data)


def test_config_keeps_the_file_physics_and_adds_friction(tmp_path: Path) -> None:
    """plant.timestep unset: the file's 2 ms and integrator; plant.friction adds to the file's damping."""
    path = _ur5e_with_site(tmp_path)
    file_model = mujoco.MjModel.from_xml_path(str(path))
    setup = build(_ur5e_config(path, plant={"friction": {"viscous": 0.5, "coulomb": [0.1] * 6}}))
    model = setup.plant.model
    assert setup.plant.timestep == model.opt.timestep == 0.002
    assert model.opt.integrator == file_model.opt.integrator
    np.testing.assert_array_equal(model.dof_damping, file_model.dof_damping + 0.5)
    np.testing.assert_array_equal(model.dof_frictionloss, file_model.dof_frictionloss + 0.1)
    np.testing.assert_array_equal(model.dof_armature, file_model.dof_armature)
    np.testing.assert_array_equal(setup.robot.mj_model.dof_damping, file_model.dof_damping)  # controller: file's


def test_config_timestep_overrides_the_file(tmp_path: Path) -> None:
    """plant.timestep given: the plant and the controller's model use it, the plant substeps."""
    setup = build(_ur5e_config(_ur5e_with_site(tmp_path), plant={"timestep": 0.0005}))
    assert setup.plant.timestep == setup.plant.model.opt.timestep == 0.0005
    assert setup.robot.mj_model.opt.timestep == 0.0005
    assert setup.simulate().length == 10  # 0.02 s at 2 ms, 4 plant steps each


def test_config_control_period_not_a_multiple_of_the_file_timestep(tmp_path: Path) -> None:
    """The file's 2 ms cannot be held for 1 ms: the message names both keys and the file's value."""
    config = _ur5e_config(_ur5e_with_site(tmp_path), control_period=0.001)
    with pytest.raises(InputError) as info:
        build(config)
    assert str(info.value) == (
        "control_period: 0.001 s is not a whole multiple of the plant timestep (0.002 s, the MJCF's "
        "<option timestep>, since plant.timestep is not set); allowed: a whole multiple of it, or set plant.timestep"
    )


def test_run_records_the_drive_in_the_trace(tmp_path: Path) -> None:
    """trace.meta['drive'] says per joint what was done with the file's actuator, JSON-ready."""
    trace = run(_ur5e_config(_ur5e_with_site(tmp_path)))
    drive = trace.meta["drive"]
    assert len(drive) == 6
    assert drive[0] == {
        "joint": "shoulder_pan_joint",
        "action": "replaced position servo",
        "actuator": "shoulder_pan",
        "detail": "kp=3500 kv=0",
        "lower": -150.0,
        "upper": 150.0,
        "source": "forcerange",
    }
    assert trace.meta["torque_limits"] == [150.0] * 3 + [28.0] * 3
    overridden = run(_ur5e_config(_ur5e_with_site(tmp_path), plant={"torque_limits": [9.0] * 6}))
    assert {(d["source"], d["upper"]) for d in overridden.meta["drive"]} == {("override", 9.0)}


# -- closed loop on the published arms --------------------------------------------------------------
def _circle_error(robot: RobotModel, q0: np.ndarray, passive: bool) -> float:
    """Largest task error [m] after 1 s of a 5 cm circle (period 2 s) through f(q0), exact model."""
    plant = Plant(RobotModel(copy.deepcopy(robot.mj_model), robot.site, robot.task, robot.joint_names))
    x0 = robot.position(q0)
    ex, ey = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    circle = Circle(x0 - 0.05 * ex, 0.05, 2.0, 0.0, axes=(ex, ey))
    period = plant.timestep
    inner = ModelBasedVelocityController(robot, robot.n, 20.0, period, passive=passive)
    trace = simulate(plant, robot, PseudoinverseResolver(robot, 35.0), inner, circle, q0, 2.0, period)
    assert trace.status == "ok"
    assert not trace["saturated"].any()
    return float(trace["error_norm"][trace["t"] >= 1.0].max())


def test_ur5e_tracks_a_circle_to_micrometres_with_passive_compensation() -> None:
    """UR5e (damping 200 and 15 N m s/rad): ≤ 1e-4 m compensated (16 µm measured), over 1 cm without."""
    spec = mujoco.MjSpec.from_file(str(UR5E))
    spec.body("wrist_3_link").add_site(name="tool")
    model = spec.compile()
    robot = RobotModel(model, "tool", Position3D())
    q0 = model.key("home").qpos.copy()
    compensated = _circle_error(robot, q0, passive=True)
    uncompensated = _circle_error(robot, q0, passive=False)
    assert compensated <= 1e-4
    assert uncompensated > 1e-2
    assert uncompensated > 1000 * compensated


def test_gen3_tracks_a_circle_to_micrometres() -> None:
    """Gen3 (implicitfast, no damping): ≤ 1e-4 m, and nothing to compensate (identical errors)."""
    robot = RobotModel.from_xml(GEN3, "pinch_site", Position3D())
    q0 = robot.mj_model.key("home").qpos.copy()
    assert not robot.has_passive_torque
    compensated = _circle_error(robot, q0, passive=True)
    assert compensated <= 1e-4
    assert _circle_error(robot, q0, passive=False) == compensated
