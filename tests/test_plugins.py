"""Methods, costs and solvers of one's own, named in YAML: both engines, results.csv, the report, and the errors.

The plugins are written into a temporary folder next to the config (imported from there, as a
config's folder is), or made known as an installed plugin (entry-point group ``redqp.plugins``).
"""

from __future__ import annotations

import csv
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import redqp.plugins as plugins
from redqp.cli import main
from redqp.compose.build import build
from redqp.config.loader import load_run_config
from redqp.costs import PlanarManipulability3

CONFIGS = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments"

#: A damped least-squares outer loop with its own damping, and a centring cost in degrees.
MODULES = {
    "my_lab/__init__.py": "",
    "my_lab/resolvers.py": '''
        import numpy as np
        from redqp.resolvers.base import OuterStep, Resolver

        class DampedLeastSquares(Resolver):
            """v = Jᵀ(J Jᵀ + λ² I)⁻¹ (ẋ_d + K x̃) + α (I − J⁺J) ∇H."""

            def __init__(self, robot, outer, cost, dt, damping=1e-3):
                super().__init__(robot)
                self._set_task_law(outer.K, outer.alpha, cost)
                self.damping = damping

            def resolve(self, state, ref, qd):
                jac = state.jacobian
                u = ref.xd_dot + self.gain * self.robot.task.error(ref.x_d, state.x)
                gram = jac @ jac.T + self.damping**2 * np.eye(jac.shape[0])
                j_sharp = jac.T @ np.linalg.inv(gram)
                s = self.secondary_velocity(state.q)
                return OuterStep(j_sharp @ u + s - j_sharp @ (jac @ s))
    ''',
    "my_costs.py": '''
        import numpy as np
        from redqp.costs.base import Cost

        class Centering(Cost):
            """H = ½ ‖q − q_t‖² [rad²], q_t given in degrees."""

            name = "centering"
            unit = "rad²"

            def __init__(self, target_deg):
                self.target = np.radians(target_deg)

            def value(self, robot, q):
                return 0.5 * float(np.sum((q - self.target) ** 2))

            def gradient(self, robot, q):
                return q - self.target

        def not_a_cost(robot):
            return 42
    ''',
    "my_solvers.py": """
        import qpsolvers

        calls = []

        def admm(problem, initvals):
            calls.append(1)
            return qpsolvers.solve_problem(problem, solver="daqp").x
    """,
}

METHOD = "{python: 'my_lab.resolvers:DampedLeastSquares', params: {damping: 0.001}}"
COST = "{python: 'my_costs:Centering', params: {target_deg: [350, 20, 110]}}"


@pytest.fixture(autouse=True)
def _forget_the_modules() -> Iterator[None]:
    """Each test imports its own copies of the plugin modules (from its own folder)."""
    yield
    for name in [m for m in sys.modules if m.split(".")[0] in ("my_lab", "my_costs", "my_solvers")]:
        del sys.modules[name]


def _write(folder: Path, outer: str, alphas: str = "[0, -1, -2, -3]", grid: str = "") -> Path:
    for name, text in MODULES.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(textwrap.dedent(text))
    config = folder / "plugins.yaml"
    config.write_text(
        "name: plugins\n"
        "experiments:\n"
        "  joint_limits:\n"
        f"    config: {CONFIGS / 'paper_joint_limits.yaml'}\n"
        f"    set: {{duration: 0.3, transient: 0.1, outer: {outer}}}\n"
        f"    grid: {{outer.alpha: {alphas}{grid}}}\n"
    )
    return config


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "results.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_a_plugin_method_and_cost_run_on_both_engines_and_reach_the_report(tmp_path: Path) -> None:
    """Eq. (10) and a plugin method, four runs each (two batches), with a plugin cost.

    Both engines give the same numbers; results.csv names the plugins; the report compares the
    plugin method with eq. (10).
    """
    grid = f", outer.method: {{pseudoinverse: pseudoinverse, dls: {METHOD}}}"
    config = _write(tmp_path, f"{{cost: {COST}}}", grid=grid)
    outs = {engine: tmp_path / engine for engine in ("batched", "serial")}
    for engine, out in outs.items():
        assert main(["run", str(config), "--out", str(out), "--engine", engine, "--jobs", "1"]) == 0
    batched, serial = _rows(outs["batched"]), _rows(outs["serial"])
    assert [r["engine"] for r in batched] == ["batched"] * 8
    assert [r["engine"] for r in serial] == ["serial"] * 8
    for one, many in zip(serial, batched, strict=True):
        assert many["cost"] == "my_costs:Centering"
        assert many["status"] == one["status"] == "ok"
        for key in ("rms_error", "max_error", "cost_initial", "cost_final"):
            assert float(many[key]) == pytest.approx(float(one[key]), rel=1e-9, abs=1e-12), key
    plugin = [r for r in serial if r["method"] == "my_lab.resolvers:DampedLeastSquares"]
    assert [r["run"] for r in plugin] == [f"joint_limits/alpha={a}/dls" for a in (0, -1, -2, -3)]
    finals = [float(r["cost_final"]) for r in plugin]
    assert finals[3] < finals[2] < finals[1] < finals[0]  # α < 0 lowers H, more the larger |α|
    report = (outs["batched"] / "report.md").read_text()
    assert "my_lab.resolvers:DampedLeastSquares" in report


def test_a_solver_function_named_in_yaml_solves_the_qp(tmp_path: Path) -> None:
    """``outer.solver: "module:function"``: the QP calls it at every step and gets daqp's results."""
    config = _write(tmp_path, "{method: qp, solver: 'my_solvers:admm', limits: [{type: position}]}", "[0, -20]")
    run = load_run_config(CONFIGS / "paper_joint_limits.yaml")
    assert run.outer.solver == "daqp"
    out = tmp_path / "out"
    assert main(["run", str(config), "--out", str(out), "--no-report", "--jobs", "1", "--engine", "serial"]) == 0
    import my_solvers  # type: ignore[import-not-found]  # imported by the run, from the config's folder

    assert len(my_solvers.calls) >= 2 * 300  # every step of both runs (the pre-flight solves one more each)
    rows = _rows(out)
    assert [r["solver"] for r in rows] == ["my_solvers:admm"] * 2
    reference = tmp_path / "daqp.yaml"
    reference.write_text(config.read_text().replace("solver: 'my_solvers:admm'", "solver: daqp"))
    assert main(["run", str(reference), "--out", str(tmp_path / "daqp"), "--no-report", "--jobs", "1"]) == 0
    for mine, theirs in zip(rows, _rows(tmp_path / "daqp"), strict=True):
        assert float(mine["rms_error"]) == pytest.approx(float(theirs["rms_error"]), rel=1e-9)


def test_a_module_name_imported_from_another_folder_is_refused(tmp_path: Path) -> None:
    """Two folders with their own ``my_costs.py`` in one process: the second is refused, not silently replaced."""
    first, second = tmp_path / "first", tmp_path / "second"
    for folder in (first, second):
        folder.mkdir()
        _write(folder, f"{{cost: {COST}}}", "[0]")
    assert type(build(load_run_config(_single(first))).cost).__name__ == "Centering"
    with pytest.raises(Exception, match=r"^outer\.cost: module 'my_costs' of .*second has the name of a module"):
        build(load_run_config(_single(second)))


def _single(folder: Path) -> Path:
    """A run config in ``folder`` with the centring cost (imported from ``folder``)."""
    path = folder / "one.yaml"
    path.write_text((CONFIGS / "paper_joint_limits.yaml").read_text().replace("cost: joint_limits", f"cost: {COST}"))
    return path


def test_an_installed_plugin_is_found_by_its_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A name without a colon is an entry point of group redqp.plugins."""
    _write(tmp_path, "{}")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(plugins, "installed", lambda: {"centering": "my_costs:Centering"})
    config = tmp_path / "one.yaml"
    config.write_text(
        (CONFIGS / "paper_joint_limits.yaml")
        .read_text()
        .replace("cost: joint_limits", "cost: {python: centering, params: {target_deg: [350, 20, 110]}}")
    )
    setup = build(load_run_config(config))
    assert type(setup.cost).__name__ == "Centering"
    assert setup.cost.value(setup.robot, np.radians([350.0, 20.0, 110.0])) == 0.0


def test_a_built_in_cost_takes_its_parameters_from_yaml(tmp_path: Path) -> None:
    """``{name: manipulability, params: {link_lengths: …}}`` builds the closed form with those lengths."""
    config = tmp_path / "one.yaml"
    config.write_text(
        (CONFIGS / "paper_manipulability.yaml")
        .read_text()
        .replace(
            "cost: manipulability ", "cost: {name: manipulability, params: {link_lengths: [0.3134, 0.3134, 0.3134]}}"
        )
    )
    cost = build(load_run_config(config)).cost
    assert isinstance(cost, PlanarManipulability3)
    assert cost.link_lengths.tolist() == [0.3134] * 3
    config.write_text(config.read_text().replace("link_lengths: [0.3134, 0.3134, 0.3134]", "lengths: [1, 1, 1]"))
    with pytest.raises(Exception, match=r"^outer\.cost\.params: unknown parameter\(s\) \['lengths'\]"):
        build(load_run_config(config))


@pytest.mark.parametrize(
    ("outer", "message"),
    [
        (
            "{method: {python: 'no_such_module:Thing'}}",
            "outer.method: cannot import 'no_such_module' from {d} or the environment: "
            "No module named 'no_such_module'",
        ),
        ("{method: {python: 'my_costs:Nothing'}}", "outer.method: module 'my_costs' has no attribute 'Nothing'"),
        (
            "{method: {python: 'my_costs:Centering'}}",
            "outer.method: 'my_costs:Centering' is the class Centering, not a Resolver; allowed: a Resolver "
            "subclass or a factory, called as (robot, outer, cost, dt, **params)",
        ),
        (
            "{cost: {python: 'my_costs:not_a_cost'}}",
            "outer.cost: 'my_costs:not_a_cost' returned a int, not a Cost; allowed: a Cost subclass (built as "
            "Class(**params)) or a factory (robot, **params) -> Cost",
        ),
        (
            "{cost: {python: 'my_costs:Centering', params: {target: [0, 0, 0]}}}",
            "outer.cost.params: my_costs:Centering refused its arguments: Centering.__init__() got an unexpected "
            "keyword argument 'target'",
        ),
        (
            "{cost: {python: 'my_costs:Centering', params: {target_deg: [0, 0]}}}",
            "outer.cost: my_costs:Centering: ∇H at the middle of the joint ranges raised ValueError: operands could "
            "not be broadcast together with shapes (3,) (2,)",
        ),
        (
            "{cost: {python: not_installed}}",
            "outer.cost: 'not_installed' is not an installed plugin (entry-point group redqp.plugins); allowed: "
            "'module:attribute' or an installed plugin (",
        ),
    ],
    ids=["no-module", "no-attribute", "wrong-class", "wrong-return", "bad-params", "wrong-shape", "not-installed"],
)
def test_bad_plugins_are_one_line_with_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], outer: str, message: str
) -> None:
    """`redqp run` refuses before running: one line naming the key, exit 2."""
    config = _write(tmp_path, outer, "[0]")
    assert main(["run", str(config), "--out", str(tmp_path / "out"), "--no-report"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert message.format(d=tmp_path) in err
