"""Which runs of a plan step together on the batched engine (:func:`redqp.execution.tasks.execute_batch` runs them).

Runs share a batch when everything but what the batched engine varies per simulation is equal:
their robot, plant, method (with its limits, solver and settings), control period, duration and
trace decimation. Per simulation may differ: the seed, ``α``, ``K``, ``K_v``, the secondary cost,
the joint ranges (``robot.limits_deg``, the paper arm's ``robot.params.ranges``; the plants'
dynamics must still agree: joints whose limits MuJoCo enforces keep their ranges, see
:func:`redqp.batched.models.plant_signature`), the inner loop's model
(exact or perturbed), the sensor, the start configuration, the reference, the transient and the
metric tolerances. Runs with obstacles or a collision limit batch too (their plants are audited
at every integration step on both engines, see :mod:`redqp.collision.audit`); the scene and
the limits are part of the method and the plant, and so shared. Runs with an approach phase, the
analytic inner model or a peer method (mink) run on the per-run engine, alone.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Literal

from redqp.config.comparison import PlannedRun
from redqp.config.schema import PaperArmParamsConfig, RunConfig
from redqp.resolvers.methods import method_spec
from redqp.simulation.trace import Trace

#: The engines ``redqp run --engine`` chooses from.
Engine = Literal["batched", "serial"]
ENGINES: tuple[str, ...] = ("batched", "serial")

#: Config keys the batched engine lets differ between the simulations of one batch.
PER_SIMULATION = (
    "name", "experiment", "seed", "transient", "metrics", "initial", "trajectory", "robot.limits_deg", "outer.alpha",
    "outer.K", "outer.cost", "inner.kv", "inner.model", "inner.perturbation", "plant.sensor",
)  # fmt: skip

#: The paper arm's default ``robot.params`` but its ranges, as :func:`batch_key` compares them.
_DEFAULT_PARAMS = {k: v for k, v in PaperArmParamsConfig().model_dump(mode="json").items() if k != "ranges"}
#: Memory the traces of one batch may take while it runs [bytes].
BATCH_MEMORY = 4 << 30
#: Joints assumed when bounding a batch's memory before its runs are built.
_JOINTS_BOUND = 32
#: Largest batch.
MAX_BATCH = 512
#: Smallest batch: smaller groups run on the per-run engine. The batched engine's fixed cost per
#: step (~0.1 ms of numpy calls) equals the per-run loop's at between 2 and 3 simulations of the
#: paper arm (pseudoinverse: 47 µs per step alone; per simulation-step 58 µs at B = 2, 37 at
#: B = 3, 29 at B = 4, 16.5 at B = 8). 4 rather than 3: a batch of runs with different costs and
#: references costs more per period (the paper comparison's), which eats a 20 % gain.
MIN_BATCH = 4


def batch_key(config: RunConfig) -> str | None:
    """What runs of one batch share, as canonical JSON; ``None``: the run cannot be batched."""
    if method_spec(config.outer.method).family == "peer" or config.inner.model == "analytic" or config.approach.enabled:
        return None
    shared = config.model_dump(mode="json")
    for key in PER_SIMULATION:
        *parents, last = key.split(".")
        node = shared
        for parent in parents:
            node = node[parent]
        node.pop(last, None)
    robot = shared["robot"]
    if robot["params"] is not None:  # the paper arm's ranges, like robot.limits_deg, are per simulation
        robot["params"].pop("ranges", None)
        if robot["params"] == _DEFAULT_PARAMS:  # the defaults given are the defaults left out
            robot["params"] = None
    return json.dumps(shared, sort_keys=True)


def plan_tasks(runs: Sequence[PlannedRun], engine: Engine, jobs: int = 1) -> list[list[PlannedRun]]:
    """Split ``runs`` into tasks: batches of runs that share a :func:`batch_key`, and single runs.

    Groups of fewer than :data:`MIN_BATCH` runs are single runs. Batches are at most
    :data:`MAX_BATCH` runs and :data:`BATCH_MEMORY` of traces; a group is cut
    into equal parts, more of them when there would be fewer tasks than ``jobs`` (so that every
    worker gets one). Tasks keep the plan's order of their first run.
    """
    if engine == "serial":
        return [[run] for run in runs]
    groups: dict[str, list[PlannedRun]] = {}
    tasks: list[list[PlannedRun]] = []
    for run in runs:
        key = batch_key(run.config)
        if key is None:
            tasks.append([run])
        elif key in groups:
            groups[key].append(run)
        else:
            groups[key] = [run]
            tasks.append(groups[key])
    for key, group in list(groups.items()):
        if len(group) < MIN_BATCH:  # not worth a batch: its runs alone, in place
            del groups[key]
            at = next(i for i, task in enumerate(tasks) if task is group)
            tasks[at : at + 1] = [[run] for run in group]
    parts = {id(group): math.ceil(len(group) / _capacity(group[0].config)) for group in groups.values()}
    while groups and len(tasks) - len(groups) + sum(parts.values()) < jobs:
        group = max(groups.values(), key=lambda g: len(g) / parts[id(g)])
        if len(group) / parts[id(group)] < 4:  # too small to be worth cutting
            break
        parts[id(group)] += 1
    out: list[list[PlannedRun]] = []
    for task in tasks:
        count = parts.get(id(task), 1)
        size = math.ceil(len(task) / count)
        out.extend(task[i : i + size] for i in range(0, len(task), size))
    return out


#: Relative cost of a control step by method family on the per-run engine (measured on the paper
#: arm: pseudoinverse about 50 µs, the QP loops about 80, mink about 170), and the batched
#: engine's share of it per simulation.
_STEP_COST = {"closed_form": 1.0, "qp": 1.6, "peer": 3.4, "plugin": 1.6}
_BATCHED_SHARE = {"closed_form": 0.4, "qp": 0.8, "peer": 1.0, "plugin": 1.0}


def estimated_cost(task: Sequence[PlannedRun]) -> float:
    """A task's expected compute time, in per-run pseudoinverse steps (for scheduling the longest first)."""
    family = method_spec(task[0].config.outer.method).family
    share = 1.0 if len(task) == 1 else _BATCHED_SHARE[family]
    steps = sum(round(r.config.duration / r.config.control_period) for r in task)
    return steps * _STEP_COST[family] * share


def _capacity(config: RunConfig) -> int:
    """How many runs like ``config`` fit in a batch (:data:`BATCH_MEMORY`, :data:`MAX_BATCH`)."""
    rows = math.ceil(round(config.duration / config.control_period) / config.trace.every)
    per_run = max(1, rows * Trace.row_bytes(_JOINTS_BOUND, 6, 7))
    return max(1, min(MAX_BATCH, BATCH_MEMORY // per_run))
