"""Bad configs give one exact line naming the file, the key path and what is allowed; exit code 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from redqp.cli import main
from redqp.config.comparison import load_plan
from redqp.config.schema import OuterConfig, PlantConfig
from redqp.costs import factory as cost_factory
from redqp.errors import ConfigError
from redqp.registry import installed_solvers
from redqp.resolvers import methods

RUN = """\
trajectory: {type: circle, center: [0.3, 0.25], radius: 0.1, period: 10}
initial: {q_deg: [350, 20, 120]}
duration: 2
"""
RUN_WITHOUT_START = RUN.replace("initial: {q_deg: [350, 20, 120]}\n", "")
OUTER_KEYS = ", ".join(OuterConfig.model_fields)  # the schema may grow; the message lists what it has
PLANT_KEYS = ", ".join(PlantConfig.model_fields)
METHODS = ", ".join(methods.METHODS)
#: What outer.method allows: a built-in name or a plugin mapping.
METHOD_ALLOWED = METHODS + " or a mapping with keys python, params, path"
COSTS = str(list(cost_factory.COSTS))

MENAGERIE = Path(__file__).resolve().parents[1] / "robots" / "menagerie"
GEN3 = MENAGERIE / "gen3_nomesh.xml"
PANDA = MENAGERIE / "panda_nomesh.xml"

#: name -> (file contents, expected message; {f} is the file, {d} its folder)
RUN_CASES: dict[str, tuple[str, str]] = {
    "mjcf_unknown_body": (
        RUN.replace("[350, 20, 120]", "[0, 15, 180, -130, 0, 55, 90]")
        + f"robot: {{mjcf: {GEN3}, body: nope_link, task: position}}\nplant: {{timestep: 0.001}}\n",
        f"{{f}}: robot.mjcf '{GEN3}': body 'nope_link' not found in the model; available bodies: ['base_link', "
        "'shoulder_link', 'half_arm_1_link', 'half_arm_2_link', 'forearm_link', 'spherical_wrist_1_link', "
        "'spherical_wrist_2_link', 'bracelet_link']",
    ),
    "mjcf_slide_joints_not_frozen": (
        RUN + f"robot: {{mjcf: {PANDA}, body: hand, task: position}}\n",
        f"{{f}}: robot.mjcf '{PANDA}': joint 'finger_joint1' is of type 'slide'; only hinge joints are supported: "
        "name the arm's hinge joints in robot.joints (the others are then frozen), e.g. "
        "['joint1', 'joint2', 'joint3', 'joint4', 'joint5', 'joint6', 'joint7']",
    ),
    "yaml_syntax": (
        "outer:\n  method: [qp\n",
        "{f}: line 3, column 1: YAML syntax error: expected ',' or ']', but got '<stream end>'",
    ),
    "duplicate_key": (
        RUN + "duration: 3\n",
        "{f}: line 4, column 1: duplicate key 'duration'; each key may appear once",
    ),
    "top_level_list": (
        "- a\n- b\n",
        "{f}: the top level is a list; allowed: a run config or a comparison (a mapping of keys)",
    ),
    "empty_file": ("", "{f}: the file is empty; allowed: a run config or a comparison (a mapping of keys)"),
    "unknown_nested_key": (
        RUN + "outer: {alpah: -20}\n",
        "{f}: outer.alpah: unknown key 'alpah' (did you mean 'alpha'?); allowed keys: " + OUTER_KEYS,
    ),
    "unknown_method": (
        RUN + "outer: {method: foo}\n",
        "{f}: outer.method: 'foo' is not allowed; allowed: " + METHOD_ALLOWED,
    ),
    "gain_out_of_range": (
        RUN + "outer: {K: -1}\n",
        "{f}: outer.K: -1 is out of range; allowed: a number > 0 or a list of numbers > 0",
    ),
    "gain_list_item": (
        RUN + "outer: {K: [35, -2, 35]}\n",
        "{f}: outer.K[1]: -2 is out of range; allowed: a number > 0",
    ),
    "wrong_type_bool": (
        RUN + "plant: {saturate: maybe}\n",
        "{f}: plant.saturate: 'maybe' is not allowed; allowed: true or false",
    ),
    "orientation_tolerance": (
        RUN + "metrics: {orientation_tolerance: 0}\n",
        "{f}: metrics.orientation_tolerance: 0 is out of range; allowed: a number > 0",
    ),
    "trajectory_type": (
        RUN.replace("type: circle", "type: spiral"),
        "{f}: trajectory.type: 'spiral' is not allowed; allowed: circle, line, fixed",
    ),
    "trajectory_missing_key": (
        RUN.replace("radius: 0.1, ", ""),
        "{f}: trajectory.radius: required key is missing; allowed: a number > 0",
    ),
    "initial_both": (
        RUN.replace("initial: {q_deg: [350, 20, 120]}", "initial: {q_deg: [350, 20, 120], ik: {phi_deg: 135}}"),
        "{f}: initial: give exactly one of initial.q_deg, initial.keyframe or initial.ik",
    ),
    "tool_body_builtin": (
        RUN + "robot: {body: link3}\n",
        "{f}: robot.body: is set but the built-in robots have the fixed tool frame, site 'ee'; "
        "allowed: robot.body only with robot.mjcf",
    ),
    "tool_site_and_body": (
        RUN + "robot: {mjcf: arm.xml, site: ee, body: link3, task: planar}\n",
        "{f}: robot: give either robot.site or robot.body as the tool frame, not both",
    ),
    "tool_offset_quat_zero": (
        RUN + "robot: {offset_quat: [0, 0, 0, 0]}\n",
        "{f}: robot.offset_quat: must be a nonzero quaternion [w, x, y, z], got [0.0, 0.0, 0.0, 0.0]",
    ),
    "params_other_robot": (
        RUN + "robot: {builtin: arm7, params: {masses: [1, 1, 1]}}\n",
        "{f}: robot.params: is set but the robot is not the built-in paper_arm; "
        "allowed: robot.params only with robot.builtin: paper_arm (and no robot.mjcf)",
    ),
    "params_negative_length": (
        RUN + "robot: {params: {lengths: [0.3, -0.3, 0.3]}}\n",
        "{f}: robot.params.lengths[1]: -0.3 is out of range; allowed: a number > 0",
    ),
    "orientation_quat_and_rpy": (
        RUN.replace(
            "period: 10}", "period: 10, orientation: {type: constant, quat: [1, 0, 0, 0], rpy_deg: [0, 0, 0]}}"
        ),
        "{f}: trajectory.orientation: give either quat or rpy_deg, not both",
    ),
    "slerp_without_end": (
        RUN.replace("period: 10}", "period: 10, orientation: {type: slerp, duration: 1}}"),
        "{f}: trajectory.orientation: give exactly one of end_quat or end_rpy_deg",
    ),
    "orientation_type": (
        RUN.replace("period: 10}", "period: 10, orientation: {type: spin}}"),
        "{f}: trajectory.orientation.type: 'spin' is not allowed; allowed: constant, slerp",
    ),
    "ik_two_seeds": (
        RUN.replace("initial: {q_deg: [350, 20, 120]}", "initial: {ik: {seed_deg: [0, 0, 0], seed_keyframe: home}}"),
        "{f}: initial.ik: give either initial.ik.seed_deg or initial.ik.seed_keyframe, not both",
    ),
    "alpha_without_cost": (
        RUN + "outer: {alpha: -20}\n",
        "{f}: outer: outer.alpha = -20.0 needs outer.cost (one of " + COSTS + ")",
    ),
    "mjcf_missing": (
        RUN + "robot: {mjcf: arm.xml, task: planar}\n",
        "{f}: robot.mjcf: file '{d}/arm.xml' does not exist; "
        "allowed: an MJCF or URDF file (relative paths are relative to the config file)",
    ),
    "transient_too_long": (
        RUN + "transient: 2.5\n",
        "{f}: transient: 2.5 s is not shorter than duration (2 s); allowed: 0 <= transient < duration",
    ),
    "limits_without_qp": (
        RUN + "outer: {limits: [{type: position}]}\n",
        "{f}: outer.limits: method 'pseudoinverse' does not use limits; "
        "allowed: limits only with the QP methods qp, qp_soft, qp_slack, qp_hierarchy and mink",
    ),
    "mink_limit_type": (
        RUN + "outer: {method: mink, limits: [{type: acceleration, max: 10}]}\n",
        "{f}: outer.limits[0].type: mink has no 'acceleration' limit; allowed: with mink: position, velocity, "
        "collision",
    ),
    "limit_type": (
        RUN + "outer: {method: qp, limits: [{type: pos}]}\n",
        "{f}: outer.limits[0].type: 'pos' is not allowed; allowed: position, velocity_damper, velocity, acceleration, "
        "collision",
    ),
    "not_finite": (
        RUN + "outer: {alpha: .inf, cost: joint_limits}\n",
        "{f}: outer.alpha: .inf is not finite; allowed: a finite number",
    ),
    "control_period": (
        RUN + "control_period: 0.0015\nplant: {timestep: 0.001}\n",
        "{f}: control_period: 0.0015 s is not a whole multiple of plant.timestep (0.001 s); "
        "allowed: a whole multiple of plant.timestep",
    ),
    "control_period_file_timestep": (
        RUN + "control_period: 0.0015\n",
        "{f}: control_period: 0.0015 s is not a whole multiple of the plant timestep (0.001 s, the MJCF's "
        "<option timestep>, since plant.timestep is not set); allowed: a whole multiple of it, or set plant.timestep",
    ),
    "limits_order": (
        RUN + "robot: {limits_deg: {q3: [10, -10]}}\n",
        "{f}: robot.limits_deg: limits of joint 'q3' must satisfy lower < upper, got [10.0, -10.0]",
    ),
    "unknown_joint_at_build": (
        RUN + "robot: {limits_deg: {q9: [-10, 10]}}\n",
        "{f}: robot.limits_deg names joint 'q9'; the robot's joints are ['q1', 'q2', 'q3']",
    ),
    "mjcf_directory": (
        RUN + "robot: {mjcf: ., task: planar}\n",
        "{f}: robot.mjcf: '{d}' is a directory, not a file; "
        "allowed: an MJCF or URDF file (relative paths are relative to the config file)",
    ),
    "mjcf_without_task": (
        RUN + f"robot: {{mjcf: {GEN3}, site: pinch_site}}\ncontrol_period: 0.002\n",
        "{f}: robot.task: required with robot.mjcf (a file has no task of its own; the built-in robots do); "
        "allowed: planar, position, pose",
    ),
    "circle_center_short": (  # the centre is what is short, not the axes that fit the task
        RUN_WITHOUT_START.replace("radius: 0.1", "radius: 0.1, axes: [[0, 1, 0], [0, 0, 1]]")
        + f"robot: {{mjcf: {GEN3}, site: pinch_site, task: position}}\ncontrol_period: 0.002\n"
        + "initial: {keyframe: home}\n",
        "{f}: trajectory.center has 2 coordinates but the task position of robot 'gen3_nomesh' has 3",
    ),
    "circle_axis_short": (
        RUN_WITHOUT_START.replace("center: [0.3, 0.25]", "center: [0.3, 0.25, 0.4], axes: [[0, 1, 0], [0, 1]]")
        + f"robot: {{mjcf: {GEN3}, site: pinch_site, task: position}}\ncontrol_period: 0.002\n"
        + "initial: {keyframe: home}\n",
        "{f}: trajectory.axes[1] has 2 coordinates but the task position of robot 'gen3_nomesh' has 3",
    ),
}

#: Comparisons next to exp.yaml (a valid run) and badexp.yaml (a run with a bad gain).
COMPARISON_CASES: dict[str, tuple[str, str]] = {
    "grid_key": (
        "experiments: {a: exp.yaml}\ngrid: {outer.alpah: [0, 1]}\n",
        "{f}: grid.outer.alpah: unknown key 'alpah' in outer (did you mean 'alpha'?); allowed keys: " + OUTER_KEYS,
    ),
    "grid_empty": (
        "experiments: {a: exp.yaml}\ngrid: {outer.method: []}\n",
        "{f}: grid.outer.method: no values; allowed: a non-empty list, or a mapping label → value",
    ),
    "grid_value": (
        "experiments:\n  a:\n    config: exp.yaml\n    set: {outer.cost: joint_limits}\n"
        "    grid: {outer.alpha: [0, abc]}\n",
        "{f}: experiments.a.grid.outer.alpha[1]: 'abc' is not allowed; allowed: a number",
    ),
    "experiment_file_missing": (
        "experiments: {a: nothere.yaml}\n",
        "{f}: experiments.a: file '{d}/nothere.yaml' does not exist; "
        "allowed: a run config file (relative paths are relative to the comparison file)",
    ),
    "error_inside_experiment_file": (
        "experiments: {a: badexp.yaml}\n",
        "{d}/badexp.yaml: outer.K: 'zero' is not allowed; allowed: a number > 0 or a list of numbers > 0",
    ),
    "base_unknown_key": (
        "base: {plant.timestpe: 0.001}\nexperiments: {a: exp.yaml}\n",
        "{f}: base.plant.timestpe: unknown key 'timestpe' in plant (did you mean 'timestep'?); "
        "allowed keys: " + PLANT_KEYS,
    ),
    "override_when_unknown_key": (
        "experiments: {a: exp.yaml}\noverrides:\n  - when: {outer.methd: qp}\n    set: {outer.solver: osqp}\n",
        "{f}: overrides[0].when.outer.methd: unknown key 'methd' in outer (did you mean 'method'?); "
        "allowed keys: " + OUTER_KEYS,
    ),
    "duplicate_run_names": (
        "runs:\n  - {name: x, config: exp.yaml}\n  - {name: x, config: exp.yaml}\n",
        "{f}: runs[1].name: run name 'x' is used twice; allowed: unique run names",
    ),
    "no_runs": (
        "name: empty\ngrid: {outer.alpha: [0]}\n",
        "{f}: no runs; allowed: an 'experiments' mapping and/or a 'runs' list",
    ),
    "comparison_unknown_key": (
        "experiment: {a: exp.yaml}\ngrid: {outer.alpha: [0]}\n",
        "{f}: experiment: unknown key 'experiment' (did you mean 'experiments'?); "
        "allowed keys: name, description, base, experiments, grid, overrides, runs, report",
    ),
    "key_in_both_grids": (
        "experiments:\n  a: {config: exp.yaml, grid: {outer.method: [qp]}}\ngrid: {outer.method: [pseudoinverse]}\n",
        "{f}: experiments.a.grid.outer.method: also in the global grid; allowed: each key in one grid only",
    ),
    "grid_makes_run_invalid": (
        "experiments: {a: exp.yaml}\ngrid: {outer.alpha: [0, -20]}\n",
        "{f}: run 'a/alpha=-20': outer: outer.alpha = -20.0 needs outer.cost (one of " + COSTS + ")",
    ),
    "limits_set_for_every_method": (
        "experiments: {a: exp.yaml}\ngrid: {outer.method: [pseudoinverse, qp]}\n"
        "base: {outer.limits: [{type: position}]}\n",
        "{f}: base.outer.limits: method 'pseudoinverse' does not use limits; "
        "allowed: limits only with the QP methods qp, qp_soft, qp_slack, qp_hierarchy and mink",
    ),
    "sweep_name": (
        "experiments: {a: exp.yaml}\ngrid: {name: [x, y]}\n",
        "{f}: grid.name: 'name' cannot be swept; allowed: any other key path",
    ),
    "report_section_unknown": (
        "experiments: {a: exp.yaml}\nreport: {sections: [summary, figurez]}\n",
        "{f}: report.sections[1]: 'figurez' is not a report section; allowed: summary, status, metadata, "
        "execution, metrics, montecarlo, distributions, robustness, claims, comparison, tight, drive, collisions, "
        "figures",
    ),
    "report_section_twice": (
        "experiments: {a: exp.yaml}\nreport: {sections: [metrics, figures, metrics]}\n",
        "{f}: report.sections[2]: 'metrics' is listed twice; allowed: each once",
    ),
    "report_figure_unknown": (
        "experiments: {a: exp.yaml}\nreport: {figures: [error, strobo]}\n",
        "{f}: report.figures[1]: 'strobo' is not a figure kind; allowed: error, difference, cost, joints, "
        "torques, strobe",
    ),
    "report_figure_twice": (
        "experiments: {a: exp.yaml}\nreport: {figures: [joints, error, joints]}\n",
        "{f}: report.figures[2]: 'joints' is listed twice; allowed: each once",
    ),
    "build_error_in_run": (
        "experiments: {a: exp.yaml}\nbase: {robot.limits_deg: {q9: [-10, 10]}}\n",
        "{f}: run 'a': robot.limits_deg names joint 'q9'; the robot's joints are ['q1', 'q2', 'q3']",
    ),
}


def _validate(path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(["validate", str(path)])
    return code, capsys.readouterr().err


@pytest.mark.parametrize("case", sorted(RUN_CASES))
def test_bad_run_config(case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Each bad run config gives exactly its one-line message and exit code 2."""
    text, expected = RUN_CASES[case]
    path = tmp_path / f"{case}.yaml"
    path.write_text(text)
    code, err = _validate(path, capsys)
    assert code == 2
    assert err == "error: " + expected.format(f=path, d=tmp_path) + "\n"


@pytest.mark.parametrize("case", sorted(COMPARISON_CASES))
def test_bad_comparison(case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Each bad comparison names the file and the key path where the problem is written."""
    (tmp_path / "exp.yaml").write_text(RUN)
    (tmp_path / "badexp.yaml").write_text(RUN + "outer: {K: zero}\n")
    text, expected = COMPARISON_CASES[case]
    path = tmp_path / f"{case}.yaml"
    path.write_text(text)
    code, err = _validate(path, capsys)
    assert code == 2
    assert err == "error: " + expected.format(f=path, d=tmp_path) + "\n"


def test_every_problem_of_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """All the schema's problems of a file are reported, one line each, in the order they are found."""
    path = tmp_path / "three.yaml"
    path.write_text(RUN.replace("radius: 0.1", "radius: -0.1") + "outer: {method: foo}\nplant: {saturate: maybe}\n")
    code, err = _validate(path, capsys)
    assert code == 2
    assert err.splitlines() == [
        f"error: {path}: plant.saturate: 'maybe' is not allowed; allowed: true or false",
        f"error: {path}: trajectory.radius: -0.1 is out of range; allowed: a number > 0",
        f"error: {path}: outer.method: 'foo' is not allowed; allowed: " + METHOD_ALLOWED,
    ]


def test_every_broken_rule(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """With the schema satisfied, every broken cross-field rule is reported."""
    path = tmp_path / "rules.yaml"
    path.write_text(RUN + "transient: 2.5\nrobot: {joints: [q1]}\n")
    code, err = _validate(path, capsys)
    assert code == 2
    assert err.splitlines() == [
        f"error: {path}: robot.joints: is set but the built-in robots have fixed joints; "
        "allowed: robot.joints only with robot.mjcf",
        f"error: {path}: transient: 2.5 s is not shorter than duration (2 s); allowed: 0 <= transient < duration",
    ]


def test_validate_goes_past_a_bad_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Every file given is checked: the good one after a bad one is reported ok, and the exit code is 2."""
    bad, good = tmp_path / "bad.yaml", tmp_path / "good.yaml"
    bad.write_text(RUN + "outer: {method: foo}\n")
    good.write_text(RUN)
    code = main(["validate", str(bad), str(good)])
    out, err = capsys.readouterr()
    assert code == 2
    assert out.startswith(f"{good}: ok, 1 run\n")
    assert [line for line in err.splitlines() if not line.startswith("warning: ")] == [
        f"error: {bad}: outer.method: 'foo' is not allowed; allowed: " + METHOD_ALLOWED,
        "1 of 2 files failed",
    ]


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A config file that does not exist is named as such."""
    path = tmp_path / "nope.yaml"
    assert _validate(path, capsys) == (2, f"error: {path}: file not found\n")


def test_solver_not_installed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A QP method naming a backend that is not installed lists the installed ones, and the plugin form."""
    path = tmp_path / "solver.yaml"
    path.write_text(RUN + "outer: {method: qp, solver: nosuch}\n")
    expected = (
        f"{path}: outer.solver: 'nosuch' is not installed; allowed: {', '.join(installed_solvers())}, "
        "or 'module:attribute' of a solver function (QP methods)"
    )
    assert _validate(path, capsys) == (2, f"error: {expected}\n")


def test_only_matching_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``redqp run --only`` with a pattern that matches no run exits 2 before running anything."""
    (tmp_path / "exp.yaml").write_text(RUN)
    path = tmp_path / "c.yaml"
    path.write_text("experiments: {a: exp.yaml}\ngrid: {outer.method: [pseudoinverse, damped_pseudoinverse]}\n")
    code = main(["run", str(path), "--only", "b/*", "--out", str(tmp_path / "out")])
    expected = (
        f"{path}: --only 'b/*' matches no run; allowed: run names, glob patterns or experiment names, "
        "e.g. a/pseudoinverse, a/damped_pseudoinverse"
    )
    assert (code, capsys.readouterr().err) == (2, f"error: {expected}\n")
    assert not (tmp_path / "out").exists()


def test_bad_command_line_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    """An unknown option is a usage error with exit code 2, like every bad input."""
    assert main(["run"]) == 2
    assert "usage: redqp run" in capsys.readouterr().err


def test_loader_raises_config_error(tmp_path: Path) -> None:
    """The library entry point raises the same one-line ConfigError the CLI prints."""
    path = tmp_path / "bad.yaml"
    path.write_text(RUN + "outer: {method: foo}\n")
    with pytest.raises(ConfigError, match=r"^.*bad\.yaml: outer\.method: 'foo' is not allowed; allowed: ") as info:
        load_plan(path)
    assert "\n" not in str(info.value)
