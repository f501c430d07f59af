"""The run configs of configs/, a user's starting points: each loads, builds and runs, briefly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from redqp.api import run_config
from redqp.compose.build import build
from redqp.config.comparison import load_plan
from redqp.config.schema import PluginConfig
from redqp.experiments import paper_config_path

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
FILES = sorted(p.name for p in CONFIGS.glob("*.yaml"))
#: Tracking time of the brief runs [s]: long enough to leave the first period and settle.
BRIEF = 0.3


def test_configs_has_the_paper_the_tight_case_each_shipped_arm_twice_and_a_custom_cost() -> None:
    """The folder's promise (configs/README.md): the paper's three, the tight case, 3 arms x 2 tasks.

    Each file says what it runs in a header comment and is listed in configs/README.md.
    """
    assert set(FILES) >= {
        "gen3_pose.yaml",
        "gen3_position.yaml",
        "joint_limits_tight.yaml",
        "panda_pose.yaml",
        "panda_position.yaml",
        "paper_joint_limits.yaml",
        "paper_manipulability.yaml",
        "paper_potential_energy.yaml",
        "ur5e_pose.yaml",
        "ur5e_position.yaml",
    }
    assert {"custom_cost.yaml", "obstacles.yaml"} <= set(FILES)
    assert (CONFIGS / "custom_cost.py").is_file()  # the cost custom_cost.yaml imports
    listed = (CONFIGS / "README.md").read_text()
    for name in [*FILES, "custom_cost.py"]:
        assert (CONFIGS / name).read_text().startswith(("#", '"""')), name
        assert f"`{name}`" in listed, name
    arms = {path.stem.split("_")[0] for path in (CONFIGS.parent / "robots" / "menagerie").glob("*_nomesh.xml")}
    assert {f"{arm}_{task}.yaml" for arm in arms for task in ("position", "pose")} <= set(FILES)


@pytest.mark.parametrize("name", FILES)
def test_each_config_runs_briefly_and_ok(name: str) -> None:
    """Every run of the file, cut to BRIEF seconds of tracking, builds and ends ok."""
    plan = load_plan(CONFIGS / name)
    assert plan.runs
    for run in plan.runs:
        config = run.config.model_copy(update={"duration": BRIEF, "transient": BRIEF / 2})
        trace = build(config).simulate()
        assert trace.status == "ok", (run.name, trace.status)
        assert trace["error_norm"].shape[0] > 0


@pytest.mark.parametrize("experiment", ["joint_limits", "potential_energy", "manipulability"])
def test_paper_configs_refer_to_the_packaged_definition(experiment: str) -> None:
    """A paper config is thin: its runs are the packaged file's run with only α swept."""
    runs = load_plan(CONFIGS / f"paper_{experiment}.yaml").runs
    packaged = load_plan(paper_config_path(experiment)).runs[0].config.model_dump()
    for run in runs:
        dump = run.config.model_dump()
        assert {k: v for k, v in dump.items() if k not in ("name", "outer")} == {
            k: v for k, v in packaged.items() if k not in ("name", "outer")
        }
        assert {k: v for k, v in dump["outer"].items() if k != "alpha"} == {
            k: v for k, v in packaged["outer"].items() if k != "alpha"
        }


def test_the_custom_cost_example_is_a_plugin_that_climbs_its_cost() -> None:
    """configs/custom_cost.yaml: H = −½ (q₂ − π/2)² of custom_cost.py rises as q2 moves toward 90°.

    The cost comes from the module next to the config (``outer.cost: {python: ...}``); its
    gradient is that of its value.
    """
    (run,) = load_plan(CONFIGS / "custom_cost.yaml").runs
    plugin = run.config.outer.cost
    assert isinstance(plugin, PluginConfig)
    assert plugin.python == "custom_cost:elbow_cost"
    assert plugin.path == CONFIGS
    setup = build(run.config)
    cost, robot = setup.cost, setup.robot
    assert cost is not None
    q = np.array([6.2, 0.3, 2.2])
    numeric = [(cost.value(robot, q + e) - cost.value(robot, q - e)) / 2e-6 for e in 1e-6 * np.eye(3)]
    np.testing.assert_allclose(cost.gradient(robot, q), numeric, atol=1e-8)
    assert cost.value(robot, np.array([6.2, np.pi / 2, 2.2])) == 0.0
    trace = run_config(run.config, duration=1.0)
    assert trace.status == "ok"
    assert trace["cost"][-1] > trace["cost"][0] + 0.1  # -0.88 → about -0.5 rad² in one second
    assert abs(trace["q"][-1, 1] - np.pi / 2) < abs(trace["q"][0, 1] - np.pi / 2)
    assert trace.meta["cost_unit"] == "rad²"
