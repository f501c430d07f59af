"""A comparison: named experiments, grids over any settings, expanded into named runs.

A comparison file looks like this (every key but ``experiments``/``runs`` is optional)::

    name: paper
    description: The paper's three experiments, four outer loops.
    base:                              # settings applied to every run
      duration: 20.0
    experiments:
      joint_limits: ../../src/redqp/experiments/paper_joint_limits.yaml  # a run config file, or
      joint_limits_tight:
        config: ../../src/redqp/experiments/paper_joint_limits.yaml  # ... a file plus settings
        set: {robot.limits_deg: {q3: [-150, 140]}}
        grid: {outer.alpha: [0, -20]}                         # swept in this experiment only
      inline:
        set: {trajectory: {type: fixed, point: [0.3, 0.3]}, initial: {q_deg: [300, 60, 60]}}
    grid:                              # swept in every experiment
      outer.method: [pseudoinverse, qp]
    overrides:                         # settings applied when every `when` key matches
      - when: {outer.method: [qp, qp_soft]}                   # a list: any of these values
        set: {outer.limits: [{type: position}]}
    runs:                              # single runs, outside every grid
      - name: extra/damped
        config: ../../src/redqp/experiments/paper_joint_limits.yaml
        set: {outer.method: damped_pseudoinverse}
    report:                            # what the report shows (default: every section in this order
      sections: [summary, status, metadata, metrics, montecarlo, robustness, claims, comparison,
                 tight, drive, figures]    # but the opt-in execution and distributions
      figures: [error, difference, cost, joints, torques, strobe]  # the figures drawn per experiment
      nominal: nominal                 # the experiment the robustness section compares the others with
      samples: seed                    # the swept key whose values are Monte Carlo samples
      distributions: {metrics: [max_error], quantiles: [0, 0.5, 1]}  # see redqp.config.distributions

Settings are nested mappings or dotted key paths (``outer.alpha``); they are merged in this order,
later ones winning, mappings merged key by key: the experiment's ``config`` file, ``base``, the
experiment's ``set``, the grid values (global grid, then the experiment's), then each matching
``overrides`` entry in order. A grid value list can instead be a mapping from a label to a value
(``outer.limits: {none: [], position: [{type: position}]}``); labels name the runs.

Runs are named ``<experiment>/<label>/...``, one label per grid key in order (global keys first):
the value for ``outer.method``, ``<key>=<value>`` otherwise (``joint_limits/qp/alpha=-20``);
:attr:`PlannedRun.file_stem` is the name made safe for a file name (``/`` → ``__``). A plain run
config file is a comparison of one run. The result is a :class:`~redqp.config.plan.Plan`; the
``report:`` key is :class:`~redqp.config.report_spec.ReportSpec`.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from redqp.config.describe import field_default
from redqp.config.expand import (
    GridValue,
    get,
    grid_points,
    grid_values,
    leaves,
    matches,
    merge,
    nest,
    run_label,
    value_label,
)
from redqp.config.loader import (
    Loc,
    config_error,
    dotted,
    key_path_problem,
    read_yaml,
    resolve_paths,
    schema_problems,
    validate_run,
)
from redqp.config.plan import UNSAFE, Plan, PlannedRun
from redqp.config.report_spec import ReportSpec, check_report
from redqp.config.schema import RunConfig
from redqp.errors import ConfigError

#: Top-level keys that make a YAML file a comparison rather than a run config.
COMPARISON_KEYS = ("experiments", "runs", "grid", "base", "overrides")
#: Names of experiments and runs: letters, digits and ``_ . = + , -`` (runs also ``/``).
_NAME = re.compile(r"[A-Za-z0-9_.=+,-]+")

GridValues = list[Any] | dict[str, Any]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ExperimentSpec(_Strict):
    """One experiment: a run config file and/or inline settings, and its own grid."""

    config: str | None = Field(None, description="run config file, relative to the comparison file")
    set: dict[str, Any] = Field(default_factory=dict, description="settings (nested or dotted keys)")
    grid: dict[str, GridValues] = Field(default_factory=dict, description="key path → values swept")


class RunSpec(_Strict):
    """A single named run outside every grid."""

    name: str
    experiment: str | None = Field(None, description="default: the run name up to its first '/'")
    config: str | None = None
    set: dict[str, Any] = Field(default_factory=dict)


class OverrideSpec(_Strict):
    """Settings applied to the runs whose settings match every ``when`` entry."""

    when: dict[str, Any]
    set: dict[str, Any]


class ComparisonConfig(_Strict):
    """The schema of a comparison file."""

    name: str | None = Field(None, description="default: the file's directory name")
    description: str = ""
    base: dict[str, Any] = Field(default_factory=dict)
    experiments: dict[str, str | ExperimentSpec] = Field(default_factory=dict)
    grid: dict[str, GridValues] = Field(default_factory=dict)
    overrides: list[OverrideSpec] = Field(default_factory=list)
    runs: list[RunSpec] = Field(default_factory=list)
    report: ReportSpec = Field(default_factory=ReportSpec)


@dataclass(frozen=True)
class _Layer:
    """Settings from one place of one file, with what they set."""

    source: str  # file
    label: str  # key path of these settings in that file ('' for a run config file)
    settings: dict[str, Any]  # nested
    item: str = ""  # for one value of a grid: '[i]' or '.<label>', placed after the grid key

    def locate(self, loc: Loc) -> str:
        if self.item:  # a grid value: grid.<key>[i] then the rest of the path inside the value
            key = next(leaf for leaf in leaves(self.settings) if tuple(loc[: len(leaf)]) == leaf)
            rest = dotted(("", *loc[len(key) :]))
            return f"{self.label}.{dotted(key)}{self.item}{rest}"
        return f"{self.label}.{dotted(loc)}" if self.label else dotted(loc)


def _check_keys(settings: dict[str, Any], source: str, label: str) -> None:
    """Refuse settings whose key paths are not settings of a run."""
    for leaf in leaves(settings):
        problem = key_path_problem([str(p) for p in leaf])
        if problem is not None:
            raise ConfigError(problem.message(source, f"{label}.{dotted(leaf)}" if label else dotted(leaf)))


def _locator(layers: list[_Layer], comparison: str, run: str) -> Any:
    file_layers = [layer for layer in layers if not layer.label]

    def locate(loc: Loc) -> tuple[str, str]:
        for layer in reversed(layers):
            for leaf in leaves(layer.settings):
                if tuple(loc[: len(leaf)]) == leaf:
                    return layer.source, layer.locate(loc)
        related = any(
            tuple(loc[: len(leaf)]) == leaf or tuple(leaf[: len(loc)]) == tuple(loc)
            for layer in layers
            if layer.label
            for leaf in leaves(layer.settings)
        )
        if file_layers and not related:
            return file_layers[-1].source, dotted(loc)
        return comparison, f"run {run!r}: {dotted(loc)}" if loc else f"run {run!r}"

    return locate


# ---------------------------------------------------------------------------------------------
# Expansion


def _grid_items(grid: dict[str, GridValues], source: str, label: str) -> list[tuple[str, list[GridValue]]]:
    """``[(key, [(value label, value, position), ...]), ...]`` after checking keys and values."""
    items = []
    for key, values in grid.items():
        where = f"{label}.{key}"
        problem = key_path_problem(key.split("."))
        if problem is not None:
            raise ConfigError(problem.message(source, where))
        if key in ("name", "experiment"):
            raise ConfigError(f"{source}: {where}: {key!r} cannot be swept; allowed: any other key path")
        pairs = grid_values(values)
        if not pairs:
            raise ConfigError(f"{source}: {where}: no values; allowed: a non-empty list, or a mapping label → value")
        labels = [p[0] for p in pairs]
        if len(set(labels)) != len(labels):
            raise ConfigError(f"{source}: {where}: values repeat ({', '.join(labels)}); allowed: distinct values")
        items.append((key, pairs))
    return items


def _read_run_file(path: Path, source: str, where: str) -> dict[str, Any]:
    if not path.is_file():
        raise ConfigError(
            f"{source}: {where}: file {str(path)!r} does not exist; "
            "allowed: a run config file (relative paths are relative to the comparison file)"
        )
    data = read_yaml(path)
    present = [k for k in COMPARISON_KEYS if k in data]
    if present:
        raise ConfigError(
            f"{source}: {where}: {str(path)!r} is a comparison (it has {present[0]!r}); allowed: a run config file"
        )
    return nest(resolve_paths(nest(data), path.parent))


def _file_layer(spec_config: str | None, base_dir: Path, source: str, where: str) -> list[_Layer]:
    if spec_config is None:
        return []
    path = Path(os.path.normpath(base_dir / spec_config)) if not Path(spec_config).is_absolute() else Path(spec_config)
    return [_Layer(str(path), "", _read_run_file(path, source, where))]


def _layer(source: str, label: str, settings: dict[str, Any], base_dir: Path, item: str = "") -> _Layer:
    nested = resolve_paths(nest(settings), base_dir)
    _check_keys(nested, source, label)
    return _Layer(source, label, nested, item)


def _build_run(
    name: str, experiment: str, layers: list[_Layer], overrides: list[_Layer], source: str, when: list[dict[str, Any]]
) -> RunConfig:
    settings: dict[str, Any] = {}
    for layer in layers:
        settings = merge(settings, layer.settings)
    applied = list(layers)
    settings = {**settings, "name": name, "experiment": experiment}  # overrides may match on them
    for condition, layer in zip(when, overrides, strict=True):
        if matches(settings, condition, field_default):
            settings = merge(settings, layer.settings)
            applied.append(layer)
    settings = {**settings, "name": name, "experiment": experiment}
    return validate_run(settings, _locator(applied, source, name))


def _comparison_model(data: dict[str, Any], source: str) -> ComparisonConfig:
    try:
        model = ComparisonConfig.model_validate(data)
    except ValidationError as exc:
        raise config_error(schema_problems(ComparisonConfig, exc), lambda loc: (source, dotted(loc))) from None
    if not model.experiments and not model.runs:
        raise ConfigError(f"{source}: no runs; allowed: an 'experiments' mapping and/or a 'runs' list")
    check_report(model.report, source)
    return model


def expand(data: dict[str, Any], path: Path) -> Plan:
    """Expand a parsed comparison file into its runs, validating each one.

    Raises:
        ConfigError: A bad key, value or file anywhere; the message names the file and key path.
    """
    source = str(path)
    base_dir = path.parent
    model = _comparison_model(data, source)
    base = [_layer(source, "base", model.base, base_dir)] if model.base else []
    global_grid = _grid_items(model.grid, source, "grid")
    when = []
    overrides = []
    for i, override in enumerate(model.overrides):
        _check_keys(nest(override.when), source, f"overrides[{i}].when")
        when.append(override.when)
        overrides.append(_layer(source, f"overrides[{i}].set", override.set, base_dir))

    planned: list[tuple[str, str, list[_Layer], dict[str, str], str]] = []
    for exp_name, raw in model.experiments.items():
        where = f"experiments.{exp_name}"
        if not _NAME.fullmatch(exp_name):
            raise ConfigError(
                f"{source}: {where}: experiment name {exp_name!r} has odd characters; "
                "allowed: letters, digits and _ . = + , -"
            )
        spec = ExperimentSpec(config=raw) if isinstance(raw, str) else raw
        layers = _file_layer(spec.config, base_dir, source, f"{where}.config" if not isinstance(raw, str) else where)
        layers += base
        if spec.set:
            layers.append(_layer(source, f"{where}.set", spec.set, base_dir))
        if not layers:
            raise ConfigError(f"{source}: {where}: no settings; allowed: a run config file (config) and/or set")
        local_grid = _grid_items(spec.grid, source, f"{where}.grid")
        both = sorted({k for k, _ in global_grid} & {k for k, _ in local_grid})
        if both:
            raise ConfigError(
                f"{source}: {where}.grid.{both[0]}: also in the global grid; allowed: each key in one grid only"
            )
        grid = global_grid + local_grid
        label_of = {k: "grid" for k, _ in global_grid} | {k: f"{where}.grid" for k, _ in local_grid}
        keys = [k for k, _ in grid]
        for point in grid_points(grid):
            parts = [exp_name]
            run_layers = list(layers)
            labels = {}
            for key, (text, value, position) in point:
                parts.append(run_label(key, text, keys))
                run_layers.append(_layer(source, label_of[key], {key: value}, base_dir, position))
                labels[key] = text
            planned.append(("/".join(parts), exp_name, run_layers, labels, where))

    for i, run_spec in enumerate(model.runs):
        where = f"runs[{i}]"
        layers = _file_layer(run_spec.config, base_dir, source, f"{where}.config") + base
        if run_spec.set:
            layers.append(_layer(source, f"{where}.set", run_spec.set, base_dir))
        experiment = run_spec.experiment or run_spec.name.split("/", 1)[0]
        planned.append((run_spec.name, experiment, layers, {}, f"{where}.name"))

    runs = []
    seen: dict[str, str] = {}
    swept = list(
        dict.fromkeys(
            [k for k, _ in global_grid]
            + [k for s in model.experiments.values() if not isinstance(s, str) for k in s.grid]
        )
    )
    for name, experiment, layers, labels, where in planned:
        if not name or any(not _NAME.fullmatch(p) for p in name.split("/")):
            raise ConfigError(
                f"{source}: {where}: run name {name!r} is not allowed; "
                "allowed: parts of letters, digits and _ . = + , - joined by /"
            )
        config = _build_run(name, experiment, layers, overrides, source, when)
        run = PlannedRun(name, experiment, config, _params(config, swept, labels))
        for other_name, stem in seen.items():
            if other_name == name or stem == run.file_stem:
                raise ConfigError(f"{source}: {where}: run name {name!r} is used twice; allowed: unique run names")
        seen[name] = run.file_stem
        runs.append(run)
    title = model.name or path.resolve().parent.name
    return Plan(path, title, model.description, tuple(runs), tuple(swept), report=model.report)


def _params(config: RunConfig, swept: list[str], labels: dict[str, str]) -> dict[str, Any]:
    dumped = config.model_dump(mode="json")
    out: dict[str, Any] = {}
    for key in swept:
        if key in labels and not _is_scalar(get(dumped, key.split("."))[1]):
            out[key] = labels[key]
        else:
            found, value = get(dumped, key.split("."))
            out[key] = value if found and _is_scalar(value) else value_label(value) if found else None
    return out


def _is_scalar(value: Any) -> bool:
    return value is None or isinstance(value, (bool, int, float, str))


def load_plan(path: str | Path) -> Plan:
    """Load a comparison file, or a run config file as a comparison of one run.

    Raises:
        ConfigError: Any problem with the file or the files it names (one line: file, key path,
            what is wrong, what is allowed).
    """
    path = Path(path)
    data = read_yaml(path)
    if any(key in data for key in COMPARISON_KEYS):
        return expand(data, path)
    settings = resolve_paths(nest(data), path.parent)
    layer = _Layer(str(path), "", settings)
    if "name" not in settings:
        settings = {**settings, "name": UNSAFE.sub("_", path.stem)}
    config = validate_run(settings, _locator([layer], str(path), path.stem))
    return Plan(path, config.name, "", (PlannedRun(config.name, config.experiment, config),), is_comparison=False)


__all__ = [
    "COMPARISON_KEYS",
    "ComparisonConfig",
    "ExperimentSpec",
    "OverrideSpec",
    "Plan",
    "PlannedRun",
    "RunSpec",
    "expand",
    "load_plan",
]
