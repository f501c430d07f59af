"""The library's entry points from a config: load it, build it, simulate it (``from redqp import …``)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, overload

from redqp.compose.build import RunSetup, build, describe_setup
from redqp.config.loader import load_run_config
from redqp.config.schema import RunConfig
from redqp.errors import InputError
from redqp.simulation import runner
from redqp.simulation.plant import Plant
from redqp.simulation.trace import Trace


def load_config(path: str | Path) -> RunConfig:
    """Read and validate one run config file (relative paths and plugins: from its folder).

    Raises:
        ConfigError: The one-line message ``<file>: <key.path>: <what is wrong>; allowed: …``.
    """
    return load_run_config(path)


def run_config(
    config: RunConfig | str | Path, *, duration: float | None = None, progress: Callable[[int, int], None] | None = None
) -> Trace:
    """Build and simulate one run on the per-run engine: a config, or the path of a run config file.

    The trace's ``meta`` records the config, the ranges, the drive and the engine, as ``redqp run``
    writes them. ``duration`` [s] overrides the config's tracking time.
    """
    if not isinstance(config, RunConfig):
        config = load_config(config)
    setup = build(config)
    trace = setup.simulate(duration, progress=progress)
    describe_setup(trace, setup)
    return trace


@overload
def simulate(
    setup: RunSetup, *, duration: float | None = None, with_approach: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> Trace: ...  # fmt: skip
@overload
def simulate(setup: Plant, *args: Any, **kwargs: Any) -> Trace: ...
def simulate(setup: RunSetup | Plant, *args: Any, **kwargs: Any) -> Trace:
    """Run the closed loop: on a built :class:`RunSetup`, or on components.

    Given a setup (:func:`build`), the config's control period, transient, trace decimation,
    approach phase, cost and sensor apply, and only ``duration``, ``with_approach`` and
    ``progress`` may be given. Given a :class:`~redqp.simulation.plant.Plant` and the other
    components, it is :func:`redqp.simulation.simulate` (its arguments and defaults).

    Raises:
        InputError: A setup with positional arguments or other keywords.
    """
    if isinstance(setup, RunSetup):
        unknown = sorted(set(kwargs) - {"duration", "with_approach", "progress"})
        if args or unknown:
            given = f"{len(args)} positional argument(s)" if args else f"keyword(s) {unknown}"
            raise InputError(
                f"simulate(setup) takes the config's settings; got {given}; allowed: duration, with_approach, progress"
            )
        return setup.simulate(**kwargs)
    return runner.simulate(setup, *args, **kwargs)
