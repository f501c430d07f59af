"""Freezing the joints a run does not control (robots/freeze.py), on Menagerie's Panda with its hand.

The frozen model must be the file's arm with the fingers welded at their reference position:
the same inertia and gravity on the arm's joints as the full model with its fingers held at
``qpos0``, no trace of the finger tendon, equality and actuator, and keyframes that keep the
arm's entries.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from redqp.compose.build import build
from redqp.config.schema import RunConfig
from redqp.errors import ModelError
from redqp.robots.model import RobotModel
from redqp.robots.taskspace import Position3D
from redqp.robots.toolframe import ToolFrame

PANDA = Path(__file__).resolve().parents[1] / "robots" / "menagerie" / "panda_nomesh.xml"
ARM = [f"joint{i}" for i in range(1, 8)]
TOOL = ToolFrame(body="hand", offset=(0.0, 0.0, 0.1034))


@pytest.fixture(scope="module")
def panda() -> RobotModel:
    return RobotModel.from_xml(PANDA, TOOL, Position3D(), ARM)


def test_the_fingers_are_frozen_with_what_depends_on_them(panda: RobotModel) -> None:
    model = panda.mj_model
    assert panda.frozen_joints == ("finger_joint1", "finger_joint2")
    assert (model.njnt, model.nv, model.nu, model.ntendon, model.neq) == (7, 7, 7, 0, 0)
    full = mujoco.MjModel.from_xml_path(str(PANDA))
    assert model.body_mass.sum() == pytest.approx(full.body_mass.sum(), rel=1e-15)  # the hand's weight stays
    np.testing.assert_array_equal(panda.keyframe("home"), full.key_qpos[0][:7])
    np.testing.assert_array_equal(model.key_ctrl[0], full.key_ctrl[0][:7])
    np.testing.assert_array_equal(panda.torque_limits, [87.0] * 4 + [12.0] * 3)


def test_frozen_model_has_the_dynamics_of_the_full_one_with_fingers_held(panda: RobotModel) -> None:
    """M and g on the arm's joints equal the full file's, fingers at qpos0, at random configurations."""
    full = mujoco.MjModel.from_xml_path(str(PANDA))
    data = mujoco.MjData(full)
    mass = np.zeros((full.nv, full.nv))
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-2.0, 2.0, 7)
        data.qpos[:] = full.qpos0
        data.qpos[:7] = q
        data.qvel[:] = 0.0
        mujoco.mj_forward(full, data)
        mujoco.mj_fullM(full, data, mass)
        np.testing.assert_allclose(panda.mass_matrix(q), mass[:7, :7], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(panda.gravity(q), data.qfrc_bias[:7], rtol=1e-12, atol=1e-12)


def test_a_slide_joint_without_robot_joints_says_how_to_freeze_it() -> None:
    with pytest.raises(ModelError) as info:
        RobotModel.from_xml(PANDA, TOOL, Position3D())
    assert str(info.value) == (
        "joint 'finger_joint1' is of type 'slide'; only hinge joints are supported: name the arm's hinge joints "
        f"in robot.joints (the others are then frozen), e.g. {ARM}"
    )


def test_an_unknown_joint_to_keep_lists_the_file_joints() -> None:
    with pytest.raises(ModelError, match=r"^joint 'joint8' not found in the MJCF model; available joints: \['joint1'"):
        RobotModel.from_xml(PANDA, TOOL, Position3D(), [*ARM[:6], "joint8"])


@pytest.mark.slow
def test_the_panda_tracks_a_circle_with_its_hand_frozen_and_its_damping_compensated() -> None:
    """The file as published (affine servos, damping 1 N m s/rad, implicit integrator): micrometres."""
    config = RunConfig.model_validate(
        {
            "robot": {"mjcf": str(PANDA), "joints": ARM, "body": "hand", "offset": [0, 0, 0.1034], "task": "position"},
            "trajectory": {
                "type": "circle",
                "center": [0.5545, -0.05, 0.5211],
                "radius": 0.05,
                "period": 2.0,
                "axes": [[0, 1, 0], [0, 0, 1]],
            },
            "initial": {"keyframe": "home"},
            "control_period": 0.002,
            "duration": 2.0,
        }
    )
    setup = build(config)
    np.testing.assert_allclose(setup.robot.position(setup.q0), [0.5545, 0.0, 0.5211], atol=1e-4)
    trace = setup.simulate()
    assert trace.status == "ok"
    steady = trace["t"] >= 1.0
    assert trace["error_norm"][steady].max() < 1e-4
    assert not trace["saturated"].any()
