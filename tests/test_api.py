"""The flat library API: every name of ``redqp.__all__``, imported lazily, and simulate on a built setup."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import redqp
from redqp import InputError, build, load_config, paper_run, run_config, simulate
from redqp.experiments import paper_config_path


def test_every_public_name_resolves_and_import_redqp_stays_light() -> None:
    """``from redqp import X`` works for all of ``__all__``; ``import redqp`` alone loads neither MuJoCo nor numpy."""
    for name in redqp.__all__:
        assert getattr(redqp, name) is not None, name
    assert sorted(dir(redqp)) == sorted(redqp.__all__)
    with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
        redqp.nothing  # noqa: B018
    loaded = subprocess.run(
        [sys.executable, "-c", "import sys, redqp; print(sorted({'mujoco', 'numpy'} & set(sys.modules)))"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert loaded.stdout.strip() == "[]"


def test_simulate_on_a_setup_takes_the_configs_period_and_transient() -> None:
    """A built setup runs at its config's T = 2 ms with its transient, not at the component defaults (1 ms, 0 s)."""
    config = paper_run("joint_limits").model_copy(update={"control_period": 0.002, "transient": 0.1})
    trace = simulate(build(config), duration=0.2)
    assert trace.length == 100
    np.testing.assert_allclose(np.diff(trace["t"]), 0.002)
    assert trace.summary["transient"] == 0.1
    with pytest.raises(InputError, match=r"^simulate\(setup\) takes the config's settings; got 1 positional"):
        simulate(build(config), 0.2)  # type: ignore[call-overload]


def test_run_config_takes_a_file_and_records_the_run(tmp_path: Path) -> None:
    """``run_config(path)`` loads, builds and simulates; the trace's metadata names the config and the engine."""
    path = tmp_path / "short.yaml"
    path.write_text(
        paper_config_path("joint_limits").read_text().replace("duration: 20.0", "duration: 0.05\ntransient: 0.01")
    )
    trace = run_config(path)
    assert trace.length == 50
    assert trace.meta["engine"] == "serial"
    assert trace.meta["config"] == load_config(path).model_dump(mode="json")
