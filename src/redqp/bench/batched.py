"""The lockstep engine's cost per simulation-step, against bare ``mj_step`` and the per-run engine.

For each model, method (``pseudoinverse``, ``qp`` with the position limit) and batch size ``B``,
a whole :func:`~redqp.batch.simulate_batch` run of ``steps`` control periods is timed and divided
by ``steps · B`` (as ``runner_step`` divides a whole :func:`~redqp.simulation.simulate` run by its
steps: trace recording and tally included). Each round times, back to back, that batch run and a
block of bare ``mj_step`` calls of the same plant model from the same start, so the two are
measured side by side under the same load. MuJoCo's pool runs one thread: the ratios are per core.
"""

from __future__ import annotations

import time
from typing import Any

import mujoco
import numpy as np

from redqp.batch import simulate_batch
from redqp.bench.cases import PERIOD, run_config
from redqp.bench.rows import Rows
from redqp.bench.timing import Stats
from redqp.config.build import build

#: Batch sizes measured (the headline ratios use :data:`HEADLINE`).
BATCH_SIZES = (1, 4, 16, 64, 256)
#: The batch size of the ``batched_*`` ratios (the targets ask for 64 simulations or more).
HEADLINE = 256
#: Models measured only up to a smaller batch (their QP steps are slow enough at 64).
LARGEST_BATCH = {"planar_30": 64}
#: The methods measured: the closed form and the QP with the joint-position limit (daqp).
BATCHED_METHODS = ("pseudoinverse", "qp")


def measure_batched(
    model: str, rows: Rows, *, steps: int = 300, rounds: int = 3, sizes: tuple[int, ...] = BATCH_SIZES
) -> None:
    """Add ``batched_step`` and ``batched_mj_step`` rows (``batch`` = size) for ``model``."""
    sizes = tuple(s for s in sizes if s <= LARGEST_BATCH.get(model, s))
    for method in BATCHED_METHODS:
        for size in sizes:
            setups = [build(run_config(model, method, "daqp", duration=steps * PERIOD)) for _ in range(size)]
            plant = setups[0].plant
            data = mujoco.MjData(plant.model)
            batched, bare = [], []
            for _ in range(rounds):
                t0 = time.perf_counter_ns()
                traces = simulate_batch(setups, steps * PERIOD, PERIOD, transient=[0.0] * size)
                batched.append((time.perf_counter_ns() - t0) / (steps * size))
                mujoco.mj_resetData(plant.model, data)
                data.qpos[plant.robot.qpos_adr] = setups[0].q0
                mujoco.mj_forward(plant.model, data)
                block = steps  # the unforced arm falls from q0: as long as the timed run, before it can go unstable
                t0 = time.perf_counter_ns()
                for _ in range(block):
                    mujoco.mj_step(plant.model, data)
                bare.append((time.perf_counter_ns() - t0) / block)
            n = setups[0].robot.n
            extra = {}
            if "qp_steps" in traces[0].meta:  # the share of QP steps DAQP had to solve (a bound binding)
                counts = [t.meta["qp_steps"] for t in traces]
                extra["backend_share"] = sum(c["backend"] + c["resolver"] for c in counts) / (steps * size)
            rows.add(
                model,
                n,
                "batched_step",
                f"{method}/daqp" if method == "qp" else method,
                Stats.of(np.array(batched)),
                batch=size,
                **extra,
            )
            rows.add(model, n, "batched_mj_step", "mj_step", Stats.of(np.array(bare)), batch=size, method_of=method)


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
