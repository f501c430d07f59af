"""Expanding comparisons: merge order, grids, overrides, names, paths and hashes."""

from __future__ import annotations

from pathlib import Path

from redqp.config.comparison import load_plan
from redqp.config.plan import Plan

RUN = """\
trajectory: {type: circle, center: [0.3, 0.25], radius: 0.1, period: 10}
initial: {q_deg: [350, 20, 120]}
duration: 2
outer: {K: 10, cost: joint_limits}
"""


def _plan(tmp_path: Path, text: str) -> Plan:
    (tmp_path / "exp.yaml").write_text(RUN)
    path = tmp_path / "c.yaml"
    path.write_text(text)
    return load_plan(path)


def test_merge_order_and_names(tmp_path: Path) -> None:
    """File < base < experiment set < grid < overrides; names list the grid values, global keys first."""
    plan = _plan(
        tmp_path,
        "base: {outer.K: 20, duration: 3}\n"
        "experiments:\n"
        "  a:\n"
        "    config: exp.yaml\n"
        "    set: {outer: {K: 30}}\n"
        "    grid: {outer.alpha: [0, -2.5]}\n"
        "grid: {outer.method: [pseudoinverse, qp]}\n"
        "overrides:\n"
        "  - when: {outer.method: qp}\n"
        "    set: {outer.K: 40, outer.limits: [{type: position}]}\n",
    )
    assert plan.names() == ["a/pseudoinverse/alpha=0", "a/pseudoinverse/alpha=-2.5", "a/qp/alpha=0", "a/qp/alpha=-2.5"]
    gains = [r.config.outer.K for r in plan.runs]
    assert gains == [30.0, 30.0, 40.0, 40.0]
    assert all(r.config.duration == 3.0 and r.config.outer.cost == "joint_limits" for r in plan.runs)
    assert [len(r.config.outer.limits) for r in plan.runs] == [0, 0, 1, 1]
    assert plan.runs[1].file_stem == "a__pseudoinverse__alpha=-2.5"
    assert plan.runs[1].params == {"outer.method": "pseudoinverse", "outer.alpha": -2.5}
    assert plan.swept == ("outer.method", "outer.alpha")
    assert all(r.config.name == r.name and r.experiment == r.config.experiment == "a" for r in plan.runs)


def test_labelled_grid_and_explicit_runs(tmp_path: Path) -> None:
    """A grid mapping labels the runs; explicit runs stay outside the grid and get every swept column."""
    plan = _plan(
        tmp_path,
        "experiments: {a: exp.yaml}\n"
        "grid: {plant.friction: {dry: {coulomb: 0.1}, wet: {viscous: 0.2}}}\n"
        "runs:\n"
        "  - {name: extra/damped, config: exp.yaml, set: {outer.method: damped_pseudoinverse}}\n",
    )
    assert plan.names() == ["a/friction=dry", "a/friction=wet", "extra/damped"]
    assert plan.runs[0].config.plant.friction.coulomb == 0.1
    assert plan.runs[1].config.plant.friction.viscous == 0.2
    assert plan.runs[2].experiment == "extra"
    assert plan.runs[2].config.outer.method == "damped_pseudoinverse"
    assert plan.runs[0].params == {"plant.friction": "dry"}
    assert set(plan.runs[2].params) == {"plant.friction"}


def test_hash_follows_the_config(tmp_path: Path) -> None:
    """The resume key changes with any setting and only with settings."""
    one = _plan(tmp_path, "experiments: {a: exp.yaml}\ngrid: {outer.alpha: [0, -1]}\n").runs
    again = _plan(tmp_path, "experiments: {a: exp.yaml}\ngrid: {outer.alpha: [0, -1]}\n").runs
    other = _plan(tmp_path, "experiments: {a: exp.yaml}\ngrid: {outer.alpha: [0, -2]}\n").runs
    assert [r.config_hash for r in one] == [r.config_hash for r in again]
    assert one[0].config_hash == other[0].config_hash
    assert one[1].config_hash != other[1].config_hash


def test_relative_mjcf_paths(tmp_path: Path) -> None:
    """A relative robot.mjcf is resolved against the file that names it."""
    (tmp_path / "robots").mkdir()
    xml = Path(__file__).resolve().parents[1] / "src" / "redqp" / "robots" / "assets" / "arm7.xml"
    (tmp_path / "robots" / "arm.xml").write_text(xml.read_text())
    plan = _plan(
        tmp_path,
        "experiments:\n  a: {config: exp.yaml, set: {robot: {mjcf: robots/arm.xml, task: position}}}\n",
    )
    assert plan.runs[0].config.robot.mjcf == (tmp_path / "robots" / "arm.xml").resolve()
