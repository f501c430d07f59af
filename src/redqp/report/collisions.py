"""The collisions section: what the plant's audit measured, per experiment and method.

Shown only when some run was audited (a finite ``min_distance``: the run had obstacles or a
collision limit, see :mod:`redqp.collision.audit`). Per experiment, a table of every run's
smallest signed distance on the plant, its time inside the influence distance, its contact time,
what avoiding cost it (largest error, fallbacks, time per step) and its status, and a figure of the
per-period minimum distance against tracking time (from the plot data's ``min_distance``), with
each collision limit's safety distance ``d_s`` where the runs' configs give one. The hand-written
``## <experiment>`` section of the folder's ``notes.md``, if any, is shown under the experiment's
heading, marked as such.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import partial

import numpy as np
from matplotlib.figure import Figure

from redqp.registry import COLLISION_DISTANCE, COLLISION_INFLUENCE
from redqp.report.blocks import Block, FigureBlock, Heading, Paragraph, Table
from redqp.report.data import ResultsData, num
from redqp.report.figures import legend_outside, panels_per_alpha
from redqp.report.runs import RunView

#: The per-step field the distance figure draws (the plot data keeps it for audited runs).
DISTANCE_FIELD = "min_distance"
_SAFETY_COLOR = "#2ca02c"
_CONTACT_COLOR = "#d62728"


def audited(runs: Sequence[RunView]) -> list[RunView]:
    """The runs whose plant was audited (a finite ``min_distance``)."""
    return [r for r in runs if not math.isnan(float(r.values.get("min_distance", math.nan)))]


def safety_distances(run: RunView) -> list[float]:
    """The safety distances ``d_s`` [m] of the run's collision limits (``distance``, or its default), if known."""
    if run.config is None:
        return []
    return [
        COLLISION_DISTANCE if limit.distance is None else float(limit.distance)
        for limit in run.config.outer.limits
        if limit.type == "collision"
    ]


def distance_figure(runs: Sequence[RunView]) -> Figure | None:
    """Smallest signed distance on the plant per control period [mm] against tracking time, one panel per α."""
    drawn = [r for r in runs if r.trace is not None and DISTANCE_FIELD in r.trace.data]
    if not drawn:
        return None
    fig, axes, panels = panels_per_alpha(
        drawn, 1, 3.0, lambda trace, _: 1e3 * np.asarray(trace[DISTANCE_FIELD], dtype=float)
    )
    for panel in panels:
        group = [r for r in drawn if r.alpha == panel.alpha]
        for d_s in sorted({d for r in group for d in safety_distances(r)}):
            panel.ax.axhline(1e3 * d_s, color=_SAFETY_COLOR, lw=1.0, ls="--", label=f"d_s = {1e3 * d_s:g} mm")
        panel.ax.axhline(0.0, color=_CONTACT_COLOR, lw=0.8, label="contact (0)")
        if panel.column == 0:
            panel.ax.set_ylabel("smallest signed distance [mm]")
    legend_outside(axes[0, -1], axes.ravel())  # every panel's methods: an α may have only some of them
    return fig


def _row(r: RunView, swept: Sequence[str]) -> tuple[str, ...]:
    def value(column: str) -> float:
        return float(r.values.get(column, math.nan))

    return (
        r.method,
        f"{r.alpha:g}",
        *(r.row.get(c, "") for c in swept),
        num(1e3 * value("min_distance"), ".3g"),
        num(value("influence_time"), ".3g"),
        num(value("contact_time"), ".3g"),
        num(1e3 * value("max_error"), ".3g"),
        num(value("solver_failures"), ".0f"),
        num(value("solve_time_median_us"), ".3g"),
        r.status.value,
    )


def collisions_section(data: ResultsData) -> list[Block]:
    """Per experiment with audited runs: its notes, the minimum-distance table and the distance figure."""
    if not audited(data.runs):
        return []
    swept = data.swept_columns()
    blocks: list[Block] = [
        Heading(2, "Collisions"),
        Paragraph(
            "The plant's audit: at every integration step the signed distance of every watched geom pair "
            "(robot–obstacles, and the robot's own pairs where asked; negative: penetration) and every contact of "
            "the robot. A run is `collided` below −`metrics.penetration_tolerance` or at any contact of the robot."
        ),
    ]
    for experiment in data.experiments():
        runs = audited(data.of(experiment))
        if not runs:
            continue
        blocks.append(Heading(3, experiment))
        if data.notes.get(experiment):
            blocks.append(Paragraph(f"**Why** (hand-written, `notes.md`): {data.notes[experiment]}"))
        blocks.append(
            Table(
                (
                    "method",
                    "α",
                    *swept,
                    "min distance [mm]",
                    "time within d_i [s]",
                    "contact time [s]",
                    "max error [mm]",
                    "fallbacks",
                    "outer step [µs]",
                    "status",
                ),
                tuple(_row(r, swept) for r in runs),
                "Smallest signed distance of the watched pairs on the plant over the whole run (higher is safer; "
                "below 0 the geoms interpenetrate), the simulated time with a robot–obstacle pair inside the "
                "influence distance d_i (`influence_time`: where a collision limit acts; d_i is the run's collision "
                f"limits' largest, else {1e2 * COLLISION_INFLUENCE:g} cm), the simulated time with a contact of "
                "the robot (less is better, 0 is none), and what avoiding costs: the largest tracking error after the "
                "transient "
                "(`max_error`), the steps on which the QP fell back (`solver_failures`: infeasible or failed "
                "solves) and the outer loop's median time per step (`solve_time_median_us`, batch-level on the "
                "batched engine).",
                key_columns=2 + len(swept),
                align="ll" + "l" * len(swept) + "rrrrrrl",
            )
        )
        figure_runs = [r for r in data.first_samples(runs) if r.trace is not None]
        if figure_runs:
            blocks.append(
                FigureBlock(
                    f"figures/{experiment}_distance.png",
                    f"{experiment}: distance",
                    "Smallest signed distance of the watched pairs on the plant in each control period [mm] against "
                    "tracking time, one panel per α, every method; the red line is contact, the dashed green lines "
                    "the collision limits' safety distances d_s; higher is safer.",
                    draw=partial(distance_figure, figure_runs),
                )
            )
    return blocks


__all__ = ["collisions_section", "distance_figure"]
