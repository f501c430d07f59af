"""`redqp inspect`: what a robot file holds and where its tool is, checked against plain MuJoCo."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from redqp.cli import main
from redqp.robots.toolframe import quat_from_rpy

ROOT = Path(__file__).resolve().parents[1]
MENAGERIE = ROOT / "robots" / "menagerie"
#: Each shipped arm and the frame ``inspect`` takes as its tool by default (kind, name).
ARMS = {
    "gen3_nomesh.xml": ("site", "pinch_site"),  # the file's only site
    "ur5e_nomesh.xml": ("body", "wrist_3_link"),  # no site: the body of the last hinge
    "panda_nomesh.xml": ("body", "hand"),  # ... followed down to the hand welded to it
}


def _inspect(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, Any]:
    assert main(["inspect", *args, "--json"]) == 0
    data: dict[str, Any] = json.loads(capsys.readouterr().out)
    return data


def _mujoco_pose(path: Path, kind: str, name: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and rotation matrix of a site or body at keyframe ``key``, by ``mj_forward`` alone."""
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(key).id)
    mujoco.mj_forward(model, data)
    frame = data.site(name) if kind == "site" else data.body(name)
    return frame.xpos.copy(), frame.xmat.reshape(3, 3).copy()


def _matrix(quat: list[float]) -> np.ndarray:
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=float))
    return out.reshape(3, 3)


@pytest.mark.parametrize("arm", sorted(ARMS))
def test_tool_pose_at_home_is_mj_forward_at_that_keyframe(arm: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Position, quaternion and rpy of the default tool at ``home`` equal plain MuJoCo's pose there."""
    kind, name = ARMS[arm]
    found = _inspect(capsys, str(MENAGERIE / arm), "--keyframe", "home")
    position, rotation = _mujoco_pose(MENAGERIE / arm, kind, name, "home")
    tool = found["tool"]
    assert tool["frame"] == f"{kind} {name!r}"
    np.testing.assert_allclose(tool["position"], position, rtol=0, atol=1e-12)
    np.testing.assert_allclose(_matrix(tool["quat"]), rotation, rtol=0, atol=1e-12)
    assert tool["quat"][0] >= 0  # of q and −q, the one with w >= 0 (the UR5e's mat2Quat gives w < 0)
    # rpy in the README's convention R = Rz(yaw) Ry(pitch) Rx(roll), the one of trajectory.orientation.rpy_deg
    np.testing.assert_allclose(_matrix(list(quat_from_rpy(np.radians(tool["rpy_deg"])))), rotation, atol=1e-12)
    key = mujoco.MjModel.from_xml_path(str(MENAGERIE / arm)).key("home")
    controlled = [j["name"] for j in found["joints"] if j["controlled"]]
    np.testing.assert_allclose(found["q_deg"], np.degrees(key.qpos[: len(controlled)]), atol=1e-12)


@pytest.mark.parametrize("arm", sorted(ARMS))
def test_the_drive_summary_names_what_replaces_each_servo(arm: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Every hinge of the shipped arms: its position servo replaced by a torque input bounded by its forcerange."""
    assert main(["inspect", str(MENAGERIE / arm), "--keyframe", "home"]) == 0
    text = capsys.readouterr().out
    drive = text.split("drive (each controlled joint gets one torque input)\n", 1)[1].split("\n\n", 1)[0]
    model = mujoco.MjModel.from_xml_path(str(MENAGERIE / arm))
    hinges = [model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    lines = drive.splitlines()
    assert [line.split(":")[0].strip() for line in lines] == hinges
    assert all("replaced position servo" in line and "N m (forcerange)" in line for line in lines)


def test_panda_fingers_are_listed_frozen_and_the_starter_names_the_arm_joints(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Slide joints a run cannot control: shown frozen, and the starter config's robot.joints leaves them out."""
    assert main(["inspect", str(MENAGERIE / "panda_nomesh.xml"), "--keyframe", "home"]) == 0
    text = capsys.readouterr().out
    assert "  finger_joint1  slide  [0, 0.04] m  frozen (not in robot.joints)\n" in text
    assert "joints: [joint1, joint2, joint3, joint4, joint5, joint6, joint7]" in text
    # the run of configs/panda_position.yaml has them frozen out of its model: still named
    assert _inspect(capsys, str(ROOT / "configs" / "panda_position.yaml"))["frozen"] == [
        "finger_joint1",
        "finger_joint2",
    ]


@pytest.mark.parametrize("arm", sorted(ARMS))
def test_the_starter_config_validates_quietly(arm: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The printed run config, saved as it is, validates with no warning: its circle starts at the tool."""
    assert main(["inspect", str(MENAGERIE / arm), "--keyframe", "home"]) == 0
    starter = capsys.readouterr().out.split("`redqp run` it):\n", 1)[1]
    config = tmp_path / "mine.yaml"
    config.write_text("".join(line.removeprefix("  ") + "\n" for line in starter.splitlines()))
    assert main(["validate", str(config)]) == 0
    assert capsys.readouterr().err == ""


def test_unbounded_servos_are_said_with_the_key_to_bound_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Servos without forcerange (as Menagerie's iiwa14): each drive unbounded, and plant.torque_limits named."""
    free = tmp_path / "gen3_free.xml"
    text = (MENAGERIE / "gen3_nomesh.xml").read_text()
    free.write_text(text.replace('forcerange="-105 105"', "").replace('forcerange="-52 52"', ""))
    found = _inspect(capsys, str(free))
    assert found["unbounded_torques"] == [f"joint_{k}" for k in range(1, 8)]
    assert all(d["lower"] is None and d["upper"] is None for d in found["drive"])
    assert main(["inspect", str(free)]) == 0
    out = capsys.readouterr().out
    assert "  joint_1: replaced position servo 'joint_1' kp=2000 kv=100; unbounded (no forcerange or " in out
    assert "bound them with plant.torque_limits: [7 numbers, N m, one per joint]" in " ".join(out.split())


_OVERLAP = """<mujoco>
  <worldbody>
    <geom name="table" type="box" size="0.5 0.5 0.05" pos="0.3 0 -0.1"/>
    <body name="link">
      <joint name="q1" type="hinge" axis="0 1 0" range="-90 90"/>
      <geom name="arm" type="capsule" fromto="0.1 0 -0.02 0.6 0 -0.02" size="0.04"/>
      <site name="ee" pos="0.6 0 -0.02"/>
    </body>
  </worldbody>
  <keyframe><key name="up" qpos="-1"/></keyframe>
</mujoco>
"""


def test_contacts_at_the_start_are_mujocos(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The capsule lying 1 cm into the table at qpos0 is listed with its depth; lifted at ``up``, none."""
    path = tmp_path / "overlap.xml"
    path.write_text(_OVERLAP)
    found = _inspect(capsys, str(path))
    assert [(c["geom1"], c["geom2"]) for c in found["contacts"]] == [("arm", "table")] * len(found["contacts"])
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert [c["distance"] for c in found["contacts"]] == [float(c.dist) for c in data.contact[: data.ncon]]
    assert min(c["distance"] for c in found["contacts"]) == pytest.approx(-0.01, abs=1e-9)
    assert _inspect(capsys, str(path), "--keyframe", "up")["contacts"] == []
    assert main(["inspect", str(path)]) == 0
    points = f" ({len(found['contacts'])} points)" if len(found["contacts"]) > 1 else ""
    assert f"contacts at the start: 'arm' - 'table': 10 mm deep{points}\n" in capsys.readouterr().out


def test_a_config_is_inspected_at_its_own_start(capsys: pytest.CaptureFixture[str]) -> None:
    """configs/gen3_pose.yaml starts at home: the same tool pose as the file at home, and the run's drive."""
    config = _inspect(capsys, str(ROOT / "configs" / "gen3_pose.yaml"))
    model = _inspect(capsys, str(MENAGERIE / "gen3_nomesh.xml"), "--keyframe", "home")
    assert config["start"] == "initial.keyframe 'home'"
    assert config["tool"] == model["tool"]
    assert config["drive"] == model["drive"]
    angles = _inspect(capsys, str(ROOT / "configs" / "gen3_pose.yaml"), "--q-deg", *["0"] * 7)
    assert angles["start"] == "--q-deg"
    assert angles["q_deg"] == [0.0] * 7


def test_bad_arguments_exit_2_with_what_is_allowed(capsys: pytest.CaptureFixture[str]) -> None:
    gen3 = str(MENAGERIE / "gen3_nomesh.xml")
    assert main(["inspect", gen3, "--keyframe", "park"]) == 2
    assert capsys.readouterr().err == (
        "error: --keyframe 'park': no such keyframe; available keyframes: ['home', 'retract']\n"
    )
    assert main(["inspect", gen3, "--q-deg", "0", "0"]) == 2
    assert capsys.readouterr().err.startswith("error: --q-deg has 2 angles; allowed: one per controlled joint, 7: ")
    assert main(["inspect", str(ROOT / "configs" / "gen3_pose.yaml"), "--site", "x"]) == 2
    assert capsys.readouterr().err == "error: --site is for model files; a config sets robot.site\n"
    assert main(["inspect", gen3, "--site", "nope"]) == 2
    assert "site 'nope' not found" in capsys.readouterr().err


def test_a_config_that_does_not_build_is_named_with_its_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """As validate says it: the file, then the key and what is wrong; a folder is refused as such."""
    path = tmp_path / "short.yaml"
    path.write_text(
        f"robot: {{mjcf: {MENAGERIE / 'gen3_nomesh.xml'}, site: pinch_site, task: position}}\n"
        "trajectory: {type: circle, center: [0.3, 0.25], radius: 0.1, period: 10}\n"
        "initial: {keyframe: home}\ncontrol_period: 0.002\n"
    )
    assert main(["inspect", str(path)]) == 2
    assert capsys.readouterr().err == (
        f"error: {path}: trajectory.center has 2 coordinates but the task position of robot 'gen3_nomesh' has 3\n"
    )
    assert main(["inspect", str(tmp_path)]) == 2
    assert capsys.readouterr().err == (
        f"error: {tmp_path}: a directory; allowed: a run config, a comparison or an MJCF/URDF file\n"
    )


def test_joints_a_run_cannot_control_are_refused_in_the_drive(capsys: pytest.CaptureFixture[str]) -> None:
    """--joints naming a finger slide: the drive says why it is refused; an unknown joint is bad input."""
    panda = str(MENAGERIE / "panda_nomesh.xml")
    arm = [f"joint{k}" for k in range(1, 8)]
    found = _inspect(capsys, panda, "--joints", *arm, "finger_joint1")
    assert found["drive"] == []
    assert found["drive_error"] == (
        "joint 'finger_joint1' is not a hinge; only hinge joints are controlled: leave it out of robot.joints "
        "(it is then frozen)"
    )
    assert main(["inspect", panda, "--joints", "joint1", "nope"]) == 2
    assert capsys.readouterr().err.startswith("error: joints ['nope'] not found in the model; available joints: ")
