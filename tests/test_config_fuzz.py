"""Property-based fuzzing of the config loader: a config is valid or a ConfigError, nothing else.

Five sources of configs, each written to a file and read by :func:`redqp.config.comparison.load_plan`
(the entry point of ``redqp run`` and ``redqp validate``): random YAML documents; random bytes
(mostly not UTF-8); random YAML-ish text; the paper's joint-limit run config with random
mutations (values replaced by wrong types, out-of-range, huge or non-finite numbers, keys deleted,
unknown keys added, values wrapped in lists); and random comparisons built from real key paths.
A config that loads is then built and probed like ``redqp run`` does before running
(:func:`redqp.execution.execute.preflight`), which must again give either nothing or a ConfigError.
Raw Python mappings (with keys and values YAML cannot produce) go through the validator directly.

The examples are derandomised, so the suite is reproducible; ``REDQP_FUZZ_EXAMPLES=5000`` explores
further.
"""

from __future__ import annotations

import copy
import math
import os
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from redqp.config.comparison import load_plan
from redqp.config.describe import schema_rows
from redqp.config.loader import dotted, validate_run
from redqp.config.plan import Plan
from redqp.config.schema import RunConfig
from redqp.costs import factory as cost_factory
from redqp.errors import ConfigError
from redqp.execution.execute import preflight
from redqp.resolvers import methods

CONFIGS = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments"
VALID = yaml.safe_load((CONFIGS / "paper_joint_limits.yaml").read_text()) | {"duration": 2.0}
FUZZ = settings(
    max_examples=int(os.environ.get("REDQP_FUZZ_EXAMPLES", "150")),
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)
#: Every key path of a run config (``outer.limits[].type`` → ``outer.limits``), for realistic keys.
KEY_PATHS = sorted({row[0].split(" ")[0].replace("[]", "") for row in schema_rows()})
WORDS = [
    *methods.METHODS,
    *("circle", "line", "fixed", "position", "velocity", "velocity_damper", "acceleration", "initial"),
    *cost_factory.COSTS,
    *("perturbed", "analytic", "mujoco"),
    *("paper_arm", "arm7", "planar_3", "planar_1", "q1", "q3", "xy", "xx", "pose", "planar", "daqp", "osqp"),
    *("exp.yaml", "missing.yaml", "arm.xml", "comparison.yaml"),
]

numbers = st.one_of(
    st.floats(),  # NaN and ±inf included
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([0, -1, 1, 1e308, -1e308, 1e-300, 10**400, 0.0015, 2.5]),
)
scalars = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=8), st.sampled_from(WORDS))
keys = st.one_of(st.sampled_from([*KEY_PATHS, *VALID, "type", "max", "gain", "q_deg", "ik"]), st.text(max_size=6))
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(keys, inner, max_size=4),
    max_leaves=10,
)
settings_maps = st.dictionaries(st.sampled_from(KEY_PATHS), values, max_size=4)


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with a valid run config ``exp.yaml`` and a malformed MJCF ``arm.xml`` to point at."""
    root = tmp_path_factory.mktemp("fuzz")
    (root / "exp.yaml").write_text(yaml.safe_dump(VALID))
    (root / "arm.xml").write_text("<mujoco><worldbody><body><joint name='a' type='slide'/></body></worldbody>")
    return root


def _load(folder: Path, content: str | bytes) -> Plan | None:
    """Write ``content`` as a config, load, build and probe it; ``None`` if refused with a ConfigError."""
    path = folder / "config.yaml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    try:
        plan = load_plan(path)
        preflight(plan, plan.runs[:2])  # two runs at most: a grid multiplies them
    except ConfigError as exc:
        text = str(exc)
        assert text.startswith(str(path)) or text.startswith(str(folder)), text
        if "MJCF could not be compiled" not in text:  # (MuJoCo's own message may span lines)
            for line in text.rstrip().split("\n"):  # one problem per line, each naming its file
                assert line.startswith(str(path)) or line.startswith(str(folder)), text
        event("refused")
        return None
    assert plan.runs
    event("valid")
    return plan


def _dump(data: Any) -> str | None:
    try:
        return yaml.safe_dump(data, allow_unicode=True)
    except (yaml.YAMLError, ValueError, OverflowError):
        return None


@FUZZ
@given(values)
def test_random_documents(folder: Path, data: Any) -> None:
    """Any YAML document loads as a plan or is refused with a ConfigError of one line per problem."""
    text = _dump(data)
    if text is not None:
        _load(folder, text)


@FUZZ
@given(st.binary(max_size=80))
def test_random_bytes(folder: Path, content: bytes) -> None:
    """Random bytes, mostly not UTF-8, are refused with a ConfigError."""
    _load(folder, content)


@FUZZ
@given(
    st.lists(st.sampled_from([*"{}[]:,-&*!|>'\"%@` \n\tab1.#?~\x00\x85", "outer:", "  ", "grid:"]), max_size=40).map(
        "".join
    )
)
def test_random_text(folder: Path, text: str) -> None:
    """YAML-like punctuation soup never escapes the loader as anything but a ConfigError."""
    _load(folder, text)


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for key, value in node.items():
            out += _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            out += _paths(value, (*prefix, index))
    return out


@st.composite
def mutated_configs(draw: st.DrawFn) -> dict[str, Any]:
    """The valid run config with 1–3 random edits at random places."""
    data = copy.deepcopy(VALID)
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(data)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent: Any = data
        for part in path[:-1]:
            parent = parent[part]
        edit = draw(st.sampled_from(["replace", "delete", "add", "wrap", "set_key"]))
        if edit == "replace":
            parent[path[-1]] = draw(values)
        elif edit == "delete":
            del parent[path[-1]]
        elif edit == "add" and isinstance(parent, dict):
            parent[draw(keys)] = draw(values)
        elif edit == "wrap":
            parent[path[-1]] = [parent[path[-1]]]
        else:  # a real setting anywhere in the schema, with a random value
            *parents, leaf = draw(st.sampled_from(KEY_PATHS)).split(".")
            node = data
            for part in parents:
                node = node.setdefault(part, {}) if isinstance(node.get(part), dict) or part not in node else {}
            node[leaf] = draw(values)
    return data


@FUZZ
@given(mutated_configs())
def test_mutated_run_config(folder: Path, data: dict[str, Any]) -> None:
    """A mutated valid config loads, builds and probes, or gives a ConfigError; nothing else escapes."""
    text = _dump(data)
    if text is not None:
        _load(folder, text)


small = st.one_of(st.floats(-400, 400), st.integers(-3, 400), st.sampled_from([0, 1e-300, 1e308, math.nan, math.inf]))
vectors = st.lists(small, max_size=8)
limits = st.fixed_dictionaries(
    {"type": st.sampled_from(["position", "velocity_damper", "velocity", "acceleration"])},
    optional={"gain": small, "horizon": small, "influence_deg": small, "safety_deg": small, "max": small | vectors},
)
#: Values of the right kind for each setting (near-valid configs reach the build and the probe).
PLAUSIBLE: dict[str, st.SearchStrategy[Any]] = {
    "robot.builtin": st.sampled_from(["paper_arm", "arm7", "planar_2", "planar_5", None]),
    "robot.task": st.sampled_from(["planar", "position", "pose", None]),
    "robot.plane": st.sampled_from(["xy", "xz", "yx", "xx"]),
    "robot.limits_deg": st.dictionaries(st.sampled_from(["q1", "q3", "q7"]), st.lists(small, min_size=2, max_size=2)),
    "plant.timestep": st.sampled_from([1e-3, 5e-4, 2e-3, 1e-9]),
    "plant.torque_limits": vectors,
    "plant.saturate": st.booleans(),
    "plant.friction.viscous": small | vectors,
    "plant.friction.coulomb": small | vectors,
    "plant.sensor.resolution_deg": small,
    "plant.sensor.position_noise_deg": small,
    "plant.sensor.delay_steps": st.integers(-1, 101),
    "trajectory": st.one_of(
        st.fixed_dictionaries({"type": st.just("circle"), "center": vectors, "radius": small, "period": small}),
        st.fixed_dictionaries({"type": st.just("line"), "end": vectors, "duration": small}),
        st.fixed_dictionaries({"type": st.just("fixed"), "point": vectors}),
    ),
    "initial": st.one_of(
        st.fixed_dictionaries({"q_deg": vectors}),
        st.fixed_dictionaries({"ik": st.fixed_dictionaries({}, optional={"phi_deg": small, "seed_deg": vectors})}),
    ),
    "approach.enabled": st.booleans(),
    "approach.start_deg": vectors,
    "outer.method": st.sampled_from(list(methods.METHODS)),
    "outer.K": small | vectors,
    "outer.alpha": small,
    "outer.cost": st.sampled_from([*cost_factory.COSTS, None]),
    "outer.limits": st.lists(limits, max_size=3),
    "outer.solver": st.sampled_from(["daqp", "osqp", "quadprog", "proxqp"]),
    "outer.solver_settings": st.dictionaries(st.sampled_from(["eps_abs", "max_iter", "foo"]), small, max_size=2),
    "outer.weights": st.dictionaries(st.sampled_from(["W", "Wt", "rho", "mu", "task", "foo"]), small, max_size=2),
    "inner.kv": small | vectors,
    "inner.model": st.sampled_from(["analytic", "mujoco", "perturbed"]),
    "inner.perturbation": st.fixed_dictionaries({}, optional={"mass": small, "com": small, "random": st.booleans()}),
    "duration": small,
    "control_period": st.sampled_from([1e-3, 2e-3, 1.5e-3]),
    "transient": small,
    "seed": st.integers(-2, 2**70),
}


@st.composite
def plausible_configs(draw: st.DrawFn) -> dict[str, Any]:
    """The valid run config with 1–4 settings given values of the right kind, often out of range."""
    data = copy.deepcopy(VALID)
    for key in draw(st.lists(st.sampled_from(sorted(PLAUSIBLE)), min_size=1, max_size=4, unique=True)):
        *parents, leaf = key.split(".")
        node = data
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = draw(PLAUSIBLE[key])
    return data


@FUZZ
@given(plausible_configs())
def test_plausible_settings(folder: Path, data: dict[str, Any]) -> None:
    """Settings of the right kind but any value: the config builds and probes, or gives a ConfigError."""
    text = _dump(data)
    if text is not None:
        _load(folder, text)


@st.composite
def comparisons(draw: st.DrawFn) -> dict[str, Any]:
    """Comparisons over real key paths: base, experiments (file, set, grid), global grid, overrides, runs."""
    data: dict[str, Any] = {}
    if draw(st.booleans()):
        data["base"] = draw(settings_maps)
    experiments = {}
    for _ in range(draw(st.integers(0, 2))):
        name = draw(st.sampled_from(["a", "b", "c/d", "", "a b"]))
        grids = st.dictionaries(st.sampled_from(KEY_PATHS), st.lists(values, max_size=3), max_size=2)
        spec = st.fixed_dictionaries(
            {},
            optional={
                "config": st.sampled_from(["exp.yaml", "missing.yaml", "arm.xml", "config.yaml"]),
                "set": settings_maps,
                "grid": grids,
            },
        )
        experiments[name] = draw(st.just("exp.yaml") | spec)
    if experiments or draw(st.booleans()):
        data["experiments"] = experiments
    if draw(st.booleans()):
        data["grid"] = draw(st.dictionaries(st.sampled_from(KEY_PATHS), st.lists(values, max_size=3), max_size=2))
    if draw(st.booleans()):
        overrides = st.fixed_dictionaries({"when": settings_maps, "set": settings_maps})
        data["overrides"] = draw(st.lists(overrides, max_size=2))
    if draw(st.booleans()):
        run = st.fixed_dictionaries(
            {"name": st.sampled_from(["x", "y/z", "", "x"])},
            optional={"config": st.just("exp.yaml"), "set": settings_maps},
        )
        data["runs"] = draw(st.lists(run, max_size=2))
    return data


@FUZZ
@given(comparisons())
def test_random_comparisons(folder: Path, data: dict[str, Any]) -> None:
    """Random comparisons over real key paths expand into valid runs or give a ConfigError."""
    text = _dump(data)
    if text is not None:
        _load(folder, text)


python_values = st.recursive(
    st.one_of(scalars, st.binary(max_size=4), st.complex_numbers(), st.tuples(numbers, numbers)),
    lambda inner: (
        st.lists(inner, max_size=3)
        | st.dictionaries(st.one_of(keys, st.integers(), st.none(), st.booleans()), inner, max_size=3)
    ),
    max_leaves=8,
)


@FUZZ
@given(st.dictionaries(st.sampled_from([*VALID, "plant", "robot", "approach"]), python_values, max_size=4))
def test_python_mappings(data: dict[str, Any]) -> None:
    """Raw Python settings (non-string keys, bytes, complex numbers, tuples) validate or give a ConfigError."""
    settings_ = copy.deepcopy(VALID) | data
    config: RunConfig | None = None
    message = ""
    try:
        config = validate_run(settings_, lambda loc: ("settings", dotted(loc)))
    except ConfigError as exc:
        message = str(exc)
    if config is None:
        assert all(line.startswith("settings: ") for line in message.split("\n")), message  # one per problem
    else:
        assert all(math.isfinite(v) for v in (config.duration, config.control_period, config.outer.alpha))
