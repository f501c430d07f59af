"""Control-aware checks: loop gains against the period, the reachable workspace, the start, the trace budget."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from redqp.compose.build import build
from redqp.compose.checks import (
    TRACE_MEMORY_BUDGET,
    Finding,
    check_budget,
    check_gains,
    check_path_start,
    check_start,
    check_torques,
    check_workspace,
    estimate,
    reach,
)
from redqp.config.schema import RunConfig
from redqp.experiments.paper import PAPER_EXPERIMENTS
from redqp.robots import LinkParameters, planar_chain
from redqp.robots.paper_arm import PaperArmParameters
from redqp.simulation.trace import FIELDS, Trace

CONFIGS = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments"
JOINT_LIMITS = yaml.safe_load((CONFIGS / "paper_joint_limits.yaml").read_text())


def _config(**settings: Any) -> RunConfig:
    data = copy.deepcopy(JOINT_LIMITS) | {"duration": 1.0}
    for key, value in settings.items():
        if key not in ("initial", "trajectory") and isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    return RunConfig.model_validate(data)


#: The paper's circle moved so that its far side (0.98 m from joint 1) is out of the arm's 0.94 m reach.
FAR = {
    "trajectory": {"type": "circle", "center": [0.5, 0.25], "radius": 0.45, "period": 10.0, "start_angle_deg": 180.0},
    "duration": 10.0,
}


def test_the_paper_runs_pass_the_checks() -> None:
    """The paper's experiments: K·T = 0.035, Kv·T ≤ 0.03, inside the workspace, every start inside its ranges.

    The manipulability q0 = [270°, 175°, 0°] is the paper's; the reconstructed [-150°, 150°] of q2
    belongs to cost (4), and that experiment runs the arm without ranges. Given those ranges, its
    start is outside them.
    """
    found = {}
    data = {name: yaml.safe_load((CONFIGS / f"paper_{name}.yaml").read_text()) for name in PAPER_EXPERIMENTS}
    for name, config in data.items():
        setup = build(RunConfig.model_validate(config))
        found[name] = [*check_gains(setup), *check_workspace(setup), *check_start(setup), *check_budget(setup)]
    assert found == {name: [] for name in PAPER_EXPERIMENTS}
    ranged = {**data["manipulability"], "robot": {"builtin": "paper_arm"}}
    assert check_start(build(RunConfig.model_validate(ranged))) == [
        Finding("initial.q_deg", "joint 'q2' starts at 175 deg, outside its range [-150, 150] deg")
    ]


def test_gain_half_the_period_warns_one_refuses() -> None:
    """K·T = 0.5 is a warning only; K·T = 1 and Kv·T = 1 are refusals; the message says why."""
    assert check_gains(build(_config(outer={"K": 500.0}))) == [
        Finding(
            "outer.K",
            "K·T = 0.5 >= 0.5: the sampled loop is poorly damped (oscillating above 1, unstable at 2)",
            "warn",
        )
    ]
    assert check_gains(build(_config(outer={"K": 1000.0}, inner={"kv": [20.0, 25.0, 1000.0]}))) == [
        Finding(
            "outer.K",
            "K·T = 1 >= 1: the sampled loop oscillates (unstable for K·T >= 2); "
            "allowed: K·T < 1 (lower the gain or control_period)",
        ),
        Finding(
            "inner.kv",
            "Kv·T = 1 >= 1: the sampled loop oscillates (unstable for Kv·T >= 2); "
            "allowed: Kv·T < 1 (lower the gain or control_period)",
        ),
    ]
    assert check_gains(build(_config(outer={"K": 35.0}, control_period=0.01))) == []  # K·T = 0.35


def test_paper_arm_reach_is_the_sum_of_its_links() -> None:
    """The paper's arm: an exact annulus around joint 1, outer radius l1 + l2 + l3, inner 0 (equal links)."""
    p = PaperArmParameters()
    setup = build(_config())
    centre, inner, outer, exact = reach(setup.robot, setup.q0)
    assert exact
    assert np.allclose(centre, 0.0)
    assert outer == pytest.approx(sum(p.lengths), abs=1e-12)
    assert inner == 0.0


def test_planar_annulus_has_a_hole_when_one_link_dominates() -> None:
    """Links 1.0, 0.3, 0.2 m: the tip reaches 0.5 m ≤ r ≤ 1.5 m, at any configuration the lengths are measured."""
    links = [
        LinkParameters(length=length, mass=1.0, com=length / 2, inertia=0.01, torque_limit=50.0, lower=-3.0, upper=3.0)
        for length in (1.0, 0.3, 0.2)
    ]
    robot = planar_chain(links)
    for q in (np.zeros(3), np.array([0.3, -1.2, 2.0])):
        _, inner, outer, exact = reach(robot, q)
        assert (inner, outer, exact) == (pytest.approx(0.5), pytest.approx(1.5), True)


def test_spatial_arm_reach_is_an_upper_bound() -> None:
    """A 7-dof arm (position task): not exact, inner radius 0, and no sampled configuration gets farther."""
    config = _config(
        robot={"builtin": "arm7"},
        inner={"kv": 20.0},
        outer={"cost": None},
        trajectory={"type": "fixed", "point": [0.3, 0.0, 0.5]},
        initial={"q_deg": [0.0, 30.0, 0.0, -60.0, 0.0, 30.0, 0.0]},
    )
    setup = build(config)
    centre, inner, outer, exact = reach(setup.robot, setup.q0)
    assert (inner, exact) == (0.0, False)
    rng = np.random.default_rng(0)
    robot = setup.robot
    for _ in range(200):
        q = rng.uniform(robot.lower, robot.upper)
        assert np.linalg.norm(robot.position(q)[:3] - centre) <= outer + 1e-12


def test_a_path_leaving_the_workspace_is_found() -> None:
    """The far circle leaves the 0.94 m reach about 4.6 s in; the finding says where and by how much."""
    [finding] = check_workspace(build(_config(**FAR)))
    assert finding == Finding(
        "trajectory",
        "the reference leaves the reachable workspace: at t = 4.57 s it is 0.943 m from the first joint, "
        "outside the annulus 0 m <= r <= 0.94 m around the first joint",
    )


def test_a_start_outside_the_ranges_is_found() -> None:
    """q2 = 160° against its [-150°, 150°] range, in degrees as the config writes it."""
    assert check_start(build(_config(initial={"q_deg": [355.7, 160.0, 125.5]}))) == [
        Finding("initial.q_deg", "joint 'q2' starts at 160 deg, outside its range [-150, 150] deg")
    ]


def test_trace_budget_refuses_a_million_seconds_and_names_the_decimation_that_fits() -> None:
    """Duration 1e6 s at 1 ms: 1e9 rows of 210 bytes, over 2 GiB; the message names trace.every; with it, accepted."""
    n, m, c = 3, 2, 2
    floats = sum({"": 1, "n": n, "m": m, "c": c}[shape] for shape, unit, _ in FIELDS.values() if unit != "bool")
    bools = sum(1 for _, unit, _ in FIELDS.values() if unit == "bool")
    assert Trace.row_bytes(n, m, c) == 8 * floats + bools
    setup = build(_config(duration=1e6))
    wall, size = estimate(setup)
    assert size == 10**9 * Trace.row_bytes(n, m, c)
    assert wall == pytest.approx(1e9 * 50e-6)
    every = -(-size // TRACE_MEMORY_BUDGET)
    findings = check_budget(setup)
    assert [f.key for f in findings] == ["duration", "trace.every"]
    assert findings[0].level == "warn"
    assert findings[0].message == f"about {wall / 60:.3g} min of wall time (1000000000 control steps at ~50 µs)"
    assert findings[1].message == (
        f"the trace would take {size / 1024**3:.3g} GiB in memory, over the budget of 2 GiB; "
        f"allowed: a shorter duration or trace.every >= {every}"
    )
    decimated = build(_config(duration=1e6, trace={"every": every}))
    assert [f.key for f in check_budget(decimated)] == ["duration"]


GEN3 = Path(__file__).resolve().parents[1] / "robots" / "menagerie" / "gen3_nomesh.xml"
#: The tool (pinch_site) of the Gen3 at its keyframe ``home`` [m] and its orientation there.
GEN3_HOME = [0.45666519, 0.0013501, 0.43372431]
GEN3_HOME_QUAT = [0.5, 0.5, 0.5, 0.5]


def _gen3(mjcf: Path = GEN3, **settings: Any) -> RunConfig:
    """A Gen3 pose run starting at ``home`` on a 5 cm circle through the tool's home position."""
    centre = [GEN3_HOME[0], GEN3_HOME[1] - 0.05, GEN3_HOME[2]]
    data: dict[str, Any] = {
        "robot": {"mjcf": str(mjcf), "site": "pinch_site", "task": "pose"},
        "trajectory": {"type": "circle", "center": centre, "radius": 0.05, "period": 2.0,
                       "axes": [[0, 1, 0], [0, 0, 1]], "orientation": {"type": "constant", "quat": GEN3_HOME_QUAT}},
        "initial": {"keyframe": "home"},
        "control_period": 0.002,
        "duration": 1.0,
    }  # fmt: skip
    return RunConfig.model_validate(data | settings)


def test_a_start_on_the_path_is_quiet_and_one_off_it_names_the_distance_and_initial_ik() -> None:
    """The tool 2 cm and 120° off x_d(0): one warning on initial.keyframe with both, and the IK as the fix.

    120° is the angle between the identity and the tool's [0.5, 0.5, 0.5, 0.5] at home.
    """
    on = build(_gen3())
    assert check_path_start(on) == []
    trajectory = on.config.trajectory.model_dump() | {"center": [GEN3_HOME[0], GEN3_HOME[1] - 0.07, GEN3_HOME[2]]}
    trajectory["orientation"] = {"type": "constant", "rpy_deg": [0.0, 0.0, 0.0]}
    off = build(_gen3(trajectory=trajectory))
    assert check_path_start(off) == [
        Finding(
            "initial.keyframe",
            "the tool starts 0.02 m from the path's start x_d(0) (more than 0.01 m) and 120 deg from its "
            "orientation (more than 1 deg), so tracking begins with a jump; start on the path with "
            "initial: {ik: {seed_keyframe: home}}, or move the path to the tool",
            "warn",
        )
    ]
    # the fix it names: the IK seeded at home puts the tool on x_d(0)
    fixed = build(_gen3(trajectory=trajectory, initial={"ik": {"seed_keyframe": "home"}}))
    assert check_path_start(fixed) == []


def test_unbounded_torques_are_named_with_plant_torque_limits(tmp_path: Path) -> None:
    """Servos without forcerange (as Menagerie's iiwa14): a warning naming plant.torque_limits; bounds silence it."""
    assert check_torques(build(_gen3())) == []  # the Gen3's servos have force ranges
    free = tmp_path / "gen3_free.xml"
    text = GEN3.read_text()
    free.write_text(text.replace('forcerange="-105 105"', "").replace('forcerange="-52 52"', ""))
    assert free.read_text() != text
    assert check_torques(build(_gen3(free))) == [
        Finding(
            "plant.torque_limits",
            "the torque inputs of all 7 joints are unbounded (the file gives no forcerange or "
            "actuatorfrcrange), so the plant never saturates; bound them with plant.torque_limits: "
            "[7 numbers, N m, one per joint]",
            "warn",
        )
    ]
    bounded = _gen3(free, plant={"torque_limits": [105, 105, 105, 105, 52, 52, 52]})
    assert check_torques(build(bounded)) == []
    assert check_torques(build(_gen3(free, plant={"saturate": False}))) == []  # nothing to bound
