r"""The execution section: how long the runs took and how fast they ran.

From ``metadata.json``'s ``execution`` record (written by ``redqp run`` when it has run runs,
:func:`redqp.report.metadata.execution_metadata`): the wall time ``W`` of that invocation, the
``N`` runs it simulated and their ``S`` control steps, hence the throughput

.. math::
    \frac{N}{W}\ \text{runs/s}, \qquad \frac{S}{W}\ \text{simulated control steps/s};

and from ``results.csv``'s ``wall_s`` column (each run's own build, simulate and save time
``w_i``) the mean number of runs in progress, :math:`\sum_i w_i / W` (at most the number of
workers). Without the record (results written before ``redqp run`` kept it) the section says so
and gives the sum and the largest of ``wall_s`` only. The engine that ran the simulations is
shown when ``metadata.json`` names it (``engine``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from redqp.report.blocks import Block, Heading, Paragraph, Table
from redqp.report.data import ResultsData, num


def duration_text(seconds: float) -> str:
    """``seconds`` in words a reader takes in: ``42.1 s``, ``14 min 3 s``, ``2 h 5 min``."""
    if not math.isfinite(seconds):
        return "—"
    if seconds < 60:
        return f"{seconds:.3g} s"
    minutes, rest = divmod(round(seconds), 60)
    if minutes < 60:
        return f"{minutes} min {rest} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes} min"


def _record(meta: dict[str, Any]) -> dict[str, Any] | None:
    record = meta.get("execution")
    needed = ("runs", "wall_s", "control_steps")
    if not isinstance(record, dict) or not all(isinstance(record.get(k), (int, float)) for k in needed):
        return None
    return record


def execution_section(data: ResultsData) -> list[Block]:
    """Wall time of the runs, runs/s and simulated control steps/s, and the engine when recorded."""
    wall = data.table["wall_s"].to_numpy(dtype=float)
    wall = wall[np.isfinite(wall)]
    total = len(data.table)
    engine = data.metadata.get("engine")
    engine_row = ("engine", str(engine) if engine else "not recorded in metadata.json")
    blocks: list[Block] = [Heading(2, "Execution: wall time and throughput")]
    record = _record(data.metadata)
    if record is None:
        blocks.append(
            Paragraph(
                "`metadata.json` does not record the wall time of `redqp run` (results written before it did), so "
                "the study's throughput is not known; the runs' own wall times (`wall_s`: build, simulate and save "
                f"one run) add up to {duration_text(float(wall.sum()))}, the longest {num(float(wall.max()), '.3g')} s."
                if wall.size
                else "Neither `metadata.json` nor `results.csv` records a wall time."
            )
        )
        blocks.append(Table(("item", "value"), (engine_row,), "What ran the simulations."))
        return blocks
    runs, seconds, steps = int(record["runs"]), float(record["wall_s"]), int(record["control_steps"])
    jobs = record.get("jobs", "?")
    executor = record.get("executor", "?")
    busy = float(wall.sum()) / seconds if seconds > 0 and runs == total else math.nan
    whole = "all" if runs == total else f"{runs} of the {total}"
    blocks.append(
        Paragraph(
            f"The last `redqp run` into this folder simulated {whole} runs in {duration_text(seconds)} of wall time "
            f"with {jobs} worker process{'es' if jobs != 1 else ''} ({executor} executor) on "
            f"{data.metadata.get('cpu', 'an unrecorded CPU')}: {runs / seconds:.3g} runs/s and "
            f"{steps / seconds:,.0f} simulated control steps/s ({steps:,} steps). Wall time is the time from "
            "the first run started to the last one recorded, as `redqp run` measured it; the machine may have been "
            "shared, and the throughput is that of this machine at that time, not a benchmark."
        )
    )
    rows = [
        ("wall time of the runs [s]", f"{seconds:.1f}"),
        ("runs simulated", f"{runs} of {total}"),
        ("worker processes", str(jobs)),
        ("throughput [runs/s]", f"{runs / seconds:.3g}"),
        ("control steps simulated", f"{steps:,}"),
        ("throughput [simulated control steps/s]", f"{steps / seconds:,.0f}"),
        ("wall time per run, median (`wall_s`) [s]", num(float(np.median(wall)), ".3g") if wall.size else "—"),
        ("wall time per run, largest (`wall_s`) [s]", num(float(wall.max()), ".3g") if wall.size else "—"),
        ("runs in progress on average (Σ wall_s / wall time)", num(busy, ".3g")),
        ("started", str(data.metadata.get("date", "unknown"))),
        ("finished", str(record.get("finished", "unknown"))),
        engine_row,
    ]
    blocks.append(
        Table(
            ("item", "value"),
            tuple(rows),
            "From `metadata.json` (`execution`, written by `redqp run`) and the `wall_s` column of `results.csv`.",
        )
    )
    if data.notes.get("execution"):
        blocks.append(Paragraph(f"**Note** (hand-written, `notes.md`): {data.notes['execution']}"))
    return blocks


__all__ = ["duration_text", "execution_section"]
