"""The paper's three experiments (Soto & Campa, §5), on reconstructed parameters.

The paper's Table 1 and circle definitions are lost; the trajectories, initial configurations and
arm parameters here are the reconstruction of ``shared/paper/RECONSTRUCTION.md`` §3–4 and are
labelled as such in every report. Gains (K, Kv) and α values are the paper's.

Example:
    >>> from redqp.experiments.paper import paper_run
    >>> from redqp.config.build import run
    >>> trace = run(paper_run("joint_limits", alpha=-20.0))  # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any

from redqp.config.schema import RunConfig
from redqp.errors import InputError

#: Experiment name -> (settings shared by its runs, the α values the paper reports).
PAPER_EXPERIMENTS: dict[str, tuple[dict[str, Any], tuple[float, ...]]] = {
    "joint_limits": (
        {
            "trajectory": {"type": "circle", "center": [0.30, 0.25], "radius": 0.10, "period": 10.0},
            "initial": {"ik": {"phi_deg": 135.0, "elbow": 1}},
            "inner": {"kv": [20.0, 25.0, 30.0]},
            "outer": {"K": 35.0, "cost": "joint_limits"},
        },
        (0.0, -20.0),
    ),
    "potential_energy": (
        {
            "trajectory": {"type": "circle", "center": [0.35, -0.30], "radius": 0.10, "period": 10.0},
            "initial": {"ik": {"phi_deg": -90.0, "elbow": 1}},
            "inner": {"kv": [16.0, 16.0, 20.0]},
            "outer": {"K": 35.0, "cost": "potential_energy"},
        },
        (0.0, -0.32, 0.32),
    ),
    "manipulability": (
        {
            "trajectory": {"type": "line", "start": "initial", "end": [-0.2, 0.311], "duration": 20.0},
            "initial": {"q_deg": [270.0, 175.0, 0.0]},
            "inner": {"kv": [16.0, 20.0, 20.0]},
            "outer": {"K": 35.0, "cost": "manipulability"},
        },
        (0.0, 45.0),
    ),
}


def paper_run(experiment: str, alpha: float = 0.0, method: str = "pseudoinverse", **outer: Any) -> RunConfig:
    """The run configuration of one of the paper's experiments.

    Args:
        experiment: ``joint_limits`` (cost (4)), ``potential_energy`` (5) or ``manipulability`` (6).
        alpha: Gradient-projection gain α.
        method: Outer-loop method (see :data:`redqp.config.schema.METHODS`).
        **outer: Further outer-loop settings (e.g. ``solver="osqp"``, ``limits=[...]``).
    """
    if experiment not in PAPER_EXPERIMENTS:
        raise InputError(f"unknown paper experiment {experiment!r}; allowed: {sorted(PAPER_EXPERIMENTS)}")
    base, _ = PAPER_EXPERIMENTS[experiment]
    settings = {**base, "outer": {**base["outer"], "alpha": alpha, "method": method, **outer}}
    name = f"{experiment}-{method}-alpha{alpha:g}"
    return RunConfig.model_validate({"name": name, "experiment": experiment, "duration": 20.0, **settings})


def paper_alphas(experiment: str) -> tuple[float, ...]:
    """The α values the paper reports for ``experiment`` (plus +0.32 for potential energy)."""
    return PAPER_EXPERIMENTS[experiment][1]
