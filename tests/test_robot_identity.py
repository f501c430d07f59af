"""Which arm a config means: only ``robot.builtin`` is a built-in arm, and ``robot.params`` sets the paper arm.

A file is never taken for the built-in arm by its name; the paper arm's parameters given in the
config reach the MJCF model and the closed form (AnalyticPaperArm) alike.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from redqp.compose.build import PAPER_ARM_HANGING_DEG, build, run
from redqp.config.schema import RunConfig
from redqp.errors import InputError
from redqp.results.metrics import compute_metrics
from redqp.robots import AnalyticPaperArm

PARAMS = {
    "lengths": [0.30, 0.28, 0.20],
    "masses": [5.0, 2.0, 0.4],
    "coms": [0.15, 0.14, 0.10],
    "inertias": [0.05, 0.02, 0.003],
    "torque_limits": [150.0, 25.0, 5.0],
}

#: The same arm written by hand: links along x, hinges about z, gravity −y, inertia (I/10, I, I).
HAND_MADE = """<mujoco model="my_arm">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.001" gravity="0 -9.81 0"><flag contact="disable"/></option>
  <worldbody>
    <body name="l1">
      <joint name="q1" axis="0 0 1" limited="false" range="3.141592653589793 6.283185307179586"/>
      <inertial pos="0.15 0 0" mass="5.0" diaginertia="0.005 0.05 0.05"/>
      <body name="l2" pos="0.30 0 0">
        <joint name="q2" axis="0 0 1" limited="false" range="-2.6179938779914944 2.6179938779914944"/>
        <inertial pos="0.14 0 0" mass="2.0" diaginertia="0.002 0.02 0.02"/>
        <body name="l3" pos="0.28 0 0">
          <joint name="q3" axis="0 0 1" limited="false" range="-2.6179938779914944 2.6179938779914944"/>
          <inertial pos="0.10 0 0" mass="0.4" diaginertia="0.0003 0.003 0.003"/>
          <site name="ee" pos="0.20 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="q1" ctrllimited="true" ctrlrange="-150 150"/>
    <motor joint="q2" ctrllimited="true" ctrlrange="-25 25"/>
    <motor joint="q3" ctrllimited="true" ctrlrange="-5 5"/>
  </actuator>
</mujoco>
"""


def _config(robot: dict, **extra: object) -> RunConfig:
    return RunConfig.model_validate(
        {
            "robot": robot,
            "trajectory": {"type": "circle", "center": [0.3, 0.25], "radius": 0.08, "period": 5.0},
            "initial": {"q_deg": [300.0, 40.0, 60.0]},
            "outer": {"alpha": -5.0, "cost": "joint_limits"},
            "duration": 1.5,
            "transient": 0.5,
            **extra,
        }
    )


@pytest.fixture
def hand_made(tmp_path: Path) -> Path:
    path = tmp_path / "paper_arm.xml"  # the built-in arm's name: still just a file
    path.write_text(HAND_MADE)
    return path


def test_params_reproduce_a_hand_made_mjcf(hand_made: Path) -> None:
    """``robot.params`` gives the same M(q), g(q), limits and run metrics as the hand-made file (1e-12)."""
    builtin = build(_config({"builtin": "paper_arm", "params": PARAMS}))
    from_file = build(_config({"mjcf": str(hand_made), "task": "planar"}))
    analytic = AnalyticPaperArm(builtin.config.robot.params.parameters())  # type: ignore[union-attr]
    for q in np.random.default_rng(5).uniform(-math.pi, math.pi, (5, 3)):
        mass = from_file.robot.mass_matrix(q)
        np.testing.assert_allclose(builtin.robot.mass_matrix(q), mass, rtol=0, atol=1e-12)
        np.testing.assert_allclose(analytic.mass_matrix(q), mass, rtol=0, atol=1e-12)
        np.testing.assert_allclose(builtin.robot.gravity(q), from_file.robot.gravity(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(analytic.gravity(q), from_file.robot.gravity(q), rtol=0, atol=1e-12)
    np.testing.assert_allclose(builtin.robot.lower, from_file.robot.lower, atol=1e-12)
    np.testing.assert_array_equal(builtin.plant.robot.torque_limits, [150.0, 25.0, 5.0])
    np.testing.assert_array_equal(from_file.plant.robot.torque_limits, [150.0, 25.0, 5.0])
    timing = {"solve_time_median_us", "solve_time_p99_us"}
    a = compute_metrics(builtin.simulate(), 0.5).as_dict()
    b = compute_metrics(from_file.simulate(), 0.5).as_dict()
    assert a.keys() == b.keys()
    for key in a.keys() - timing:
        # a planar task has no orientation, a run without obstacles no collision audit: NaN in both
        if key.endswith("orientation_error") or key in ("min_distance", "contact_time", "influence_time"):
            assert math.isnan(a[key]), key
            assert math.isnan(b[key]), key
        else:
            assert a[key] == pytest.approx(b[key], rel=1e-12, abs=1e-12), key


def test_default_params_are_the_reconstruction() -> None:
    """No ``robot.params``: the reconstructed arm, bit for bit (the paper comparison is unchanged)."""
    default = build(_config({"builtin": "paper_arm"}))
    given = build(_config({"builtin": "paper_arm", "params": {}}))
    q = np.radians([300.0, 40.0, 60.0])
    np.testing.assert_array_equal(default.robot.mass_matrix(q), given.robot.mass_matrix(q))


def test_analytic_inner_model_follows_the_params() -> None:
    """``inner.model: analytic`` with ``robot.params`` is the same arm: the run matches MuJoCo's model."""
    robot = {"builtin": "paper_arm", "params": PARAMS}
    analytic, mujoco_model = run(_config(robot, inner={"model": "analytic"})), run(_config(robot))
    assert analytic.status == mujoco_model.status == "ok"
    np.testing.assert_allclose(analytic["q"], mujoco_model["q"], rtol=0, atol=1e-9)


def test_a_file_named_paper_arm_is_not_the_builtin_arm(hand_made: Path) -> None:
    """Closed form and the hanging approach start belong to ``robot.builtin: paper_arm`` only."""
    robot = {"mjcf": str(hand_made), "task": "planar"}
    with pytest.raises(InputError) as info:
        build(_config(robot, inner={"model": "analytic"}))
    assert str(info.value) == (
        "inner.model 'analytic' exists only for the built-in paper_arm (robot.builtin), not 'paper_arm'"
    )
    with pytest.raises(InputError) as info:
        build(_config(robot, initial={"ik": {"phi_deg": 0.0}}))
    assert str(info.value) == (
        "initial.ik.phi_deg (closed-form IK (15)) exists only for the built-in paper_arm (robot.builtin)"
    )
    approach = {"enabled": True, "duration": 1.0}
    np.testing.assert_array_equal(build(_config(robot, approach=approach)).approach.start, np.zeros(3))  # type: ignore[union-attr]
    builtin = build(_config({"builtin": "paper_arm"}, approach=approach))
    np.testing.assert_array_equal(builtin.approach.start, np.radians(PAPER_ARM_HANGING_DEG))  # type: ignore[union-attr]


def test_ik_of_the_paper_arm_file_stays_inside_its_ranges(hand_made: Path) -> None:
    """The damped least-squares IK of the file (no closed form) starts inside the joint ranges."""
    setup = build(_config({"mjcf": str(hand_made), "task": "planar"}, initial={"ik": {}}))
    assert setup.robot.within_limits(setup.q0)
    np.testing.assert_allclose(setup.robot.position(setup.q0), setup.trajectory.sample(0.0).x_d, atol=1e-10)
