"""The paper's three experiments (Soto & Campa, §5), on reconstructed parameters.

Each experiment is defined once, by a run config shipped with the package,
``src/redqp/experiments/paper_<experiment>.yaml``: the gains (K, Kv) and α values are the
paper's; the trajectories, the initial configurations of the joint-limit and potential-energy
experiments and the arm's parameters are reconstructed (``docs/reconstruction.md``).
:func:`paper_run` loads that file; the comparisons in ``comparisons/`` refer to the same files.

Example:
    >>> from redqp.experiments.paper import paper_run
    >>> from redqp.compose.build import run
    >>> trace = run(paper_run("joint_limits", alpha=-20.0))  # doctest: +SKIP
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from redqp.config.loader import dotted, load_run_config, validate_run
from redqp.config.schema import RunConfig
from redqp.errors import InputError

#: Experiment name -> the α values the paper reports for it (+0.32 added for potential energy,
#: whose text gives α = −0.32 but describes the energy rising for α > 0).
PAPER_ALPHAS: dict[str, tuple[float, ...]] = {
    "joint_limits": (0.0, -20.0),
    "potential_energy": (0.0, -0.32, 0.32),
    "manipulability": (0.0, 45.0),
}

#: The paper's experiments, in the paper's order: costs (4), (5) and (6).
PAPER_EXPERIMENTS: tuple[str, ...] = tuple(PAPER_ALPHAS)


def _check(experiment: str) -> None:
    if experiment not in PAPER_ALPHAS:
        raise InputError(f"unknown paper experiment {experiment!r}; allowed: {sorted(PAPER_ALPHAS)}")


def paper_config_path(experiment: str) -> Path:
    """The packaged run config file of ``experiment`` (``redqp run`` accepts it as it is).

    Raises:
        InputError: ``experiment`` is not one of :data:`PAPER_EXPERIMENTS`.
    """
    _check(experiment)
    return Path(str(resources.files("redqp.experiments").joinpath(f"paper_{experiment}.yaml")))


def paper_run(experiment: str, alpha: float | None = None, method: str | None = None, **outer: Any) -> RunConfig:
    """The run configuration of one of the paper's experiments, read from its packaged YAML file.

    ``paper_run(e)`` is ``load_run_config(paper_config_path(e))`` named ``<e>-<method>-alpha<α>``;
    the arguments replace outer-loop settings of the file (``outer.alpha``, ``outer.method``,
    ``outer.<key>``), and the result is validated like a config file.

    Args:
        experiment: ``joint_limits`` (cost (4)), ``potential_energy`` (5) or ``manipulability`` (6).
        alpha: Gradient-projection gain α (``None``: the file's, 0).
        method: Outer-loop method (see :data:`redqp.config.schema.METHODS`; ``None``: the file's,
            ``pseudoinverse``).
        **outer: Further outer-loop settings (e.g. ``solver="osqp"``, ``limits=[...]``).

    Raises:
        InputError: ``experiment`` is not one of :data:`PAPER_EXPERIMENTS`.
        ConfigError: The settings are invalid; one line naming ``outer.<key>`` and what is allowed.
    """
    path = paper_config_path(experiment)
    data = load_run_config(path).model_dump()
    given = {"alpha": alpha, "method": method}
    data["outer"] = {**data["outer"], **{k: v for k, v in given.items() if v is not None}, **outer}
    source = f"paper_run({experiment!r})"
    config = validate_run(data, lambda loc: (source, dotted(loc)))
    name = f"{experiment}-{config.outer.method}-alpha{config.outer.alpha:g}"
    return config.model_copy(update={"name": name})


def paper_alphas(experiment: str) -> tuple[float, ...]:
    """The α values the paper reports for ``experiment`` (plus +0.32 for potential energy).

    Raises:
        InputError: ``experiment`` is not one of :data:`PAPER_EXPERIMENTS`.
    """
    _check(experiment)
    return PAPER_ALPHAS[experiment]
