"""The batched engine's cost per simulation-step, against bare ``mj_step`` and the per-run engine.

For each model, method (``pseudoinverse``, ``qp`` with the position limit) and batch size ``B``,
a whole :func:`~redqp.batched.simulate_batch` run of ``steps`` control periods is timed and divided
by ``steps · B`` (as ``runner_step`` divides a whole :func:`~redqp.simulation.simulate` run by its
steps: trace recording and tally included). Each round times, back to back, that batch run and a
block of bare ``mj_step`` calls of the same plant model from the same start, so the two are
measured side by side under the same load. MuJoCo's pool runs one thread: the ratios are per core.

On that path the position limit never binds, so the QP steps take the vectorised first iterate.
The binding case (:func:`measure_binding`) is the paper's tightened-limit experiment at α = 0 for
2 s: q1 sits on its bound on about 65 % of the steps, each of which DAQP solves on its row; its
ratio ``batched_qp_binding_step_over_mj_step`` is reported with that share of DAQP steps.

The collision case (:func:`measure_collision_batch`) is ``qp`` with the collision limit (damper)
on the paper arm's joint-limit circle beside the post of :mod:`redqp.bench.collision` (one
obstacle, the links against it: three pairs), audited on the plants at every integration step,
from 2 s of tracking on (links 2 and 3 within the limit's influence distance); its ratio is
``batched_collision_step_over_mj_step``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from redqp.batched import simulate_batch
from redqp.bench.cases import PERIOD, run_config
from redqp.bench.collision import FROM_S, scene_config
from redqp.bench.rows import Rows
from redqp.bench.timing import Stats
from redqp.compose.build import RunSetup, build
from redqp.config.schema import RunConfig
from redqp.registry import DEFAULT_BACKEND
from redqp.simulation.trace import Trace

#: Batch sizes measured (the headline ratios use :data:`HEADLINE`).
BATCH_SIZES = (1, 4, 16, 64, 256)
#: The batch size of the ``batched_*`` ratios (the targets ask for 64 simulations or more).
HEADLINE = 256
#: Models measured only up to a smaller batch (their QP steps are slow enough at 64).
LARGEST_BATCH = {"planar_30": 64}
#: The methods measured: the closed form and the QP with the joint-position limit (the default backend).
BATCHED_METHODS = ("pseudoinverse", "qp")


#: The binding case: the paper's tightened-limit experiment (q3's upper limit at 130°) at α = 0,
#: where q1 sits on its 360° bound from 0.7 s of tracking on, i.e. on 65 % of the steps of a 2 s run.
BINDING_LIMITS_DEG = {"q3": [-150.0, 130.0]}
#: Control periods of a timed binding run (2 s).
BINDING_STEPS = 2000
#: The most ``mj_step`` calls timed per round: the unforced arm falls from q0, and a block this
#: long ends before it can go unstable.
_BARE_BLOCK = 500


def _time_batch(setups: list[RunSetup], steps: int, rounds: int) -> tuple[list[float], list[float], list[Trace]]:
    """Per round, a whole batched run [ns per simulation-step] and bare ``mj_step`` [ns] back to back."""
    size, plant = len(setups), setups[0].plant
    data = mujoco.MjData(plant.model)
    batched, bare = [], []
    traces: list[Trace] = []
    for _ in range(rounds):
        t0 = time.perf_counter_ns()
        traces = simulate_batch(setups, steps * PERIOD, PERIOD, transient=[0.0] * size)
        batched.append((time.perf_counter_ns() - t0) / (steps * size))
        mujoco.mj_resetData(plant.model, data)
        data.qpos[plant.robot.qpos_adr] = setups[0].q0
        mujoco.mj_forward(plant.model, data)
        block = min(steps, _BARE_BLOCK)
        t0 = time.perf_counter_ns()
        for _ in range(block):
            mujoco.mj_step(plant.model, data)
        bare.append((time.perf_counter_ns() - t0) / block)
    return batched, bare, traces


def _backend_share(traces: list[Trace], steps: int) -> dict[str, float]:
    """The share of the QP steps DAQP (or the run's own resolver) solved: a bound binding; empty without QP."""
    if "qp_steps" not in traces[0].meta:
        return {}
    counts = [t.meta["qp_steps"] for t in traces]
    return {"backend_share": sum(c["backend"] + c["resolver"] for c in counts) / (steps * len(traces))}


def measure_batched(
    model: str, rows: Rows, *, steps: int = 300, rounds: int = 3, sizes: tuple[int, ...] = BATCH_SIZES
) -> None:
    """Add ``batched_step`` and ``batched_mj_step`` rows (``batch`` = size) for ``model``."""
    sizes = tuple(s for s in sizes if s <= LARGEST_BATCH.get(model, s))
    for method in BATCHED_METHODS:
        for size in sizes:
            setups = [build(run_config(model, method, DEFAULT_BACKEND, duration=steps * PERIOD)) for _ in range(size)]
            batched, bare, traces = _time_batch(setups, steps, rounds)
            n = setups[0].robot.n
            label = f"{method}/{DEFAULT_BACKEND}" if method == "qp" else method
            extra = _backend_share(traces, steps)
            rows.add(model, n, "batched_step", label, Stats.of(np.array(batched)), batch=size, **extra)
            rows.add(model, n, "batched_mj_step", "mj_step", Stats.of(np.array(bare)), batch=size, method_of=method)


def binding_config() -> RunConfig:
    """The binding case's run: the bench's paper-arm ``qp`` (position limit, default backend) at α = 0, q3 ≤ 130°."""
    data = run_config("paper_arm", "qp", DEFAULT_BACKEND, duration=BINDING_STEPS * PERIOD).model_dump()
    data["robot"]["limits_deg"] = BINDING_LIMITS_DEG
    data["outer"]["alpha"] = 0.0
    data["name"] = "bench-paper_arm-qp-binding"
    return RunConfig.model_validate(data)


def _measure_case(
    rows: Rows, config: RunConfig, case: str, size: int, rounds: int, steps: int,
    extra: Callable[[list[Trace]], dict[str, Any]],
) -> None:  # fmt: skip
    """Time ``size`` copies of the paper-arm ``qp`` run ``config``: rows ``batched_<case>_step`` and ``…_mj_step``.

    ``extra(traces)`` (the traces of the timed runs) adds its entries to the step's row.
    """
    setups = [build(config) for _ in range(size)]
    batched, bare, traces = _time_batch(setups, steps, rounds)
    n = setups[0].robot.n
    step = Stats.of(np.array(batched))
    rows.add("paper_arm", n, f"batched_{case}_step", f"qp/{DEFAULT_BACKEND}", step, batch=size, **extra(traces))
    rows.add("paper_arm", n, f"batched_{case}_mj_step", "mj_step", Stats.of(np.array(bare)), batch=size, method_of="qp")


def _case_rows(rows: Rows, case: str) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """The step and ``mj_step`` rows :func:`_measure_case` added for ``case`` (``None``: not measured)."""
    step = next((r for r in rows.rows if r["kind"] == f"batched_{case}_step"), None)
    if step is None:
        return None
    return step, next(r for r in rows.rows if r["kind"] == f"batched_{case}_mj_step")


def measure_binding(rows: Rows, *, size: int = HEADLINE, rounds: int = 3, steps: int = BINDING_STEPS) -> None:
    """Add ``batched_binding_step`` (with its ``backend_share``) and ``batched_binding_mj_step`` rows (paper arm)."""
    config = binding_config().model_copy(update={"duration": steps * PERIOD})
    _measure_case(rows, config, "binding", size, rounds, steps, lambda traces: _backend_share(traces, steps))


def binding_ratio(rows: Rows) -> tuple[dict[str, float], dict[str, str]]:
    """``batched_qp_binding_step_over_mj_step`` and ``…_backend_share`` from :func:`measure_binding`'s rows."""
    found = _case_rows(rows, "binding")
    if found is None:
        return {}, {}
    step, bare = found
    size, share = step["batch"], step.get("backend_share", float("nan"))
    key = "batched_qp_binding_step_over_mj_step"
    return (
        {key: step["median_us"] / bare["median_us"], "batched_qp_binding_backend_share": share},
        {
            key: f"paper_arm, q3 ≤ 130°, α = 0: batched_binding_step[qp/daqp, B={size}] per simulation / mj_step "
            f"(same rounds); DAQP solved {share:.0%} of the steps",
            "batched_qp_binding_backend_share": "share of the binding case's QP steps a bound made DAQP solve",
        },
    )


#: Batch size of the collision case (the target asks for 64 simulations or more).
COLLISION_BATCH = 64
#: Control periods of a timed collision run.
COLLISION_STEPS = 300


def collision_batch_config(steps: int) -> RunConfig:
    """The collision case's run: :func:`~redqp.bench.collision.scene_config` from its 2 s state, ``steps`` periods."""
    start = build(scene_config(FROM_S)).simulate()
    data = scene_config(steps * PERIOD).model_dump()
    data["initial"] = {"q_deg": np.degrees(start["q"][-1]).tolist()}
    data["name"] = "bench-collision-batched"
    return RunConfig.model_validate(data)


def measure_collision_batch(
    rows: Rows, *, size: int = COLLISION_BATCH, rounds: int = 3, steps: int = COLLISION_STEPS
) -> None:
    """Add ``batched_collision_step`` and ``batched_collision_mj_step`` rows (paper arm, module docstring)."""

    def pairs(traces: list[Trace]) -> dict[str, Any]:
        return {"pairs": len(traces[0].meta["collision"]["pairs"])}

    _measure_case(rows, collision_batch_config(steps), "collision", size, rounds, steps, pairs)


def collision_batch_ratio(rows: Rows) -> tuple[dict[str, float], dict[str, str]]:
    """``batched_collision_step_over_mj_step`` from :func:`measure_collision_batch`'s rows."""
    found = _case_rows(rows, "collision")
    if found is None:
        return {}, {}
    step, bare = found
    key = "batched_collision_step_over_mj_step"
    return (
        {key: step["median_us"] / bare["median_us"]},
        {
            key: f"paper_arm beside a post ({step['pairs']} pairs, audited plants): batched_collision_step[qp/daqp + "
            f"collision, B={step['batch']}] per simulation / mj_step (same rounds)"
        },
    )


def _median(rows: Rows, model: str, kind: str, size: int, method: str) -> float:
    for row in rows.rows:
        which = row["method"] if kind == "batched_step" else row.get("method_of")
        if row["model"] == model and row["kind"] == kind and row.get("batch") == size and which == method:
            return float(row["median_us"])
    return float("nan")


def batched_ratios(rows: Rows, models: tuple[str, ...]) -> tuple[dict[str, float], dict[str, str]]:
    """``batched_pinv_step_over_mj_step``, ``batched_qp_step_over_mj_step``, ``batched_over_serial_pinv`` per model.

    The paper arm's keys are bare; the other models' carry their name (``…_arm7``, ``…_planar_30``).
    """
    out: dict[str, float] = {}
    what: dict[str, str] = {}
    for model in models:
        suffix = "" if model == "paper_arm" else f"_{model}"
        sizes = [r["batch"] for r in rows.rows if r["model"] == model and r["kind"] == "batched_step"]
        if not sizes:
            continue
        size = HEADLINE if HEADLINE in sizes else max(sizes)
        for method, key in (
            ("pseudoinverse", "batched_pinv_step_over_mj_step"),
            ("qp", "batched_qp_step_over_mj_step"),
        ):
            out[key + suffix] = _median(rows, model, "batched_step", size, method) / _median(
                rows, model, "batched_mj_step", size, method
            )
            what[key + suffix] = f"{model}: batched_step[{method}, B={size}] per simulation / mj_step (same rounds)"
        serial = rows.median(model, "runner_step", "pseudoinverse")
        out["batched_over_serial_pinv" + suffix] = serial / _median(rows, model, "batched_step", size, "pseudoinverse")
        what["batched_over_serial_pinv" + suffix] = (
            f"{model}: runner_step[pseudoinverse] (per-run engine) / batched_step[pseudoinverse, B={size}] per sim"
        )
    return out, what


def scaling(rows: Rows) -> list[dict[str, Any]]:
    """Per model, method and batch size: µs per simulation-step and its ratio to ``mj_step`` (the figure's data).

    For the QP also the share of its steps that DAQP solved (a bound binding; the others took the
    vectorised first iterate).
    """
    out = []
    for row in rows.rows:
        if row["kind"] == "batched_step":
            bare = _median(rows, row["model"], "batched_mj_step", row["batch"], row["method"])
            out.append({"model": row["model"], "method": row["method"], "batch": row["batch"], "us": row["median_us"],
                        "over_mj_step": row["median_us"] / bare,
                        "backend_share": row.get("backend_share")})  # fmt: skip
    return out
