"""The two-loop controller on the MuJoCo plant: tracking and the paper's four claims.

Runs use the reconstructed parameters of the paper's arm (docs/reconstruction.md). Claims are
asserted as inequalities with stated margins, not as copied numbers.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from redqp.compose.build import run
from redqp.config.schema import RunConfig
from redqp.experiments.paper import paper_alphas, paper_run
from redqp.robots.arm7 import ARM7_HOME
from redqp.simulation.trace import Trace

pytestmark = pytest.mark.slow

#: Tracking-error bound after the first second with an exact inner-loop model [m].
EXACT_MODEL_ERROR = 1e-4


def _with(config: RunConfig, **sections: dict) -> RunConfig:
    data = config.model_dump()
    for key, update in sections.items():
        data[key] = {**data[key], **update}
    return RunConfig.model_validate(data)


@functools.cache
def _paper_trace(experiment: str, alpha: float, model: str = "mujoco", saturate: bool = True) -> Trace:
    config = _with(paper_run(experiment, alpha), inner={"model": model}, plant={"saturate": saturate})
    return run(config)


def _after_first_second(trace: Trace) -> np.ndarray:
    return trace["error_norm"][trace["t"] >= trace.tracking_start + 1.0]


PAPER_RUNS = [(e, a) for e in ("joint_limits", "potential_energy", "manipulability") for a in paper_alphas(e)]


@pytest.mark.parametrize(("experiment", "alpha"), PAPER_RUNS)
@pytest.mark.parametrize("model", ["mujoco", "analytic"])
def test_exact_model_tracks_below_bound_after_one_second(experiment, alpha, model):
    """With the exact model (MuJoCo's or the closed form) and no saturation, ‖x̃‖ < 1e-4 m after 1 s."""
    trace = _paper_trace(experiment, alpha, model, saturate=False)
    assert trace.status == "ok"
    assert _after_first_second(trace).max() < EXACT_MODEL_ERROR


@pytest.mark.parametrize("experiment", ["joint_limits", "potential_energy", "manipulability"])
def test_claim1_error_small_and_similar_whatever_alpha(experiment):
    """Claim 1: on the plant the error norm stays below 1e-4 m after 1 s for every α (so also within 1e-4 m)."""
    peaks = [_after_first_second(_paper_trace(experiment, a)).max() for a in paper_alphas(experiment)]
    assert max(peaks) < EXACT_MODEL_ERROR


def test_claim2_joint_limit_cost_ends_lower_with_negative_alpha():
    """Claim 2: α = −20 ends with a joint-limit cost at least 30 % below α = 0."""
    h0 = _paper_trace("joint_limits", 0.0)["cost"][-1]
    h20 = _paper_trace("joint_limits", -20.0)["cost"][-1]
    assert h20 < 0.7 * h0


def test_claim3_potential_energy_follows_the_sign_of_alpha():
    """Claim 3: U ends at least 2 J lower with α = −0.32 and 2 J higher with α = +0.32 than with α = 0."""
    u = {a: _paper_trace("potential_energy", a)["cost"][-1] for a in (-0.32, 0.0, 0.32)}
    assert u[-0.32] < u[0.0] - 2.0
    assert u[0.32] > u[0.0] + 2.0


def test_claim4_manipulability_ends_higher_with_positive_alpha():
    """Claim 4: α = 45 ends with a manipulability at least 50 % above α = 0."""
    w0 = _paper_trace("manipulability", 0.0)["cost"][-1]
    w45 = _paper_trace("manipulability", 45.0)["cost"][-1]
    assert w45 > 1.5 * w0


def test_torque_limits_are_not_reached_in_the_paper_runs():
    """The reconstructed torque limits leave the paper's runs unsaturated (so claims are not saturation effects)."""
    for experiment, alpha in PAPER_RUNS:
        assert not _paper_trace(experiment, alpha)["saturated"].any()


def _arm7_circle(alpha: float) -> Trace:
    config = RunConfig.model_validate(
        {
            "robot": {"builtin": "arm7"},
            "trajectory": {
                "type": "circle",
                "center": [0.5, 0.0, 0.45],
                "radius": 0.1,
                "period": 5.0,
                "axes": [[0, 1, 0], [0, 0, 1]],
            },
            "initial": {"ik": {"seed_deg": np.degrees(ARM7_HOME).tolist()}},
            "inner": {"kv": 20.0},
            "outer": {"K": 35.0, "alpha": alpha, "cost": "manipulability"},
            "duration": 5.0,
        }
    )
    return run(config)


def test_arm7_tracks_a_3d_circle_while_increasing_manipulability():
    """The 7-dof arm tracks a 3-D position circle (< 1e-4 m after 1 s) and α > 0 raises w above α = 0."""
    plain, maximised = _arm7_circle(0.0), _arm7_circle(5.0)
    for trace in (plain, maximised):
        assert trace.status == "ok"
        assert _after_first_second(trace).max() < EXACT_MODEL_ERROR
    assert maximised["cost"][-1] > plain["cost"][-1] * 1.05
