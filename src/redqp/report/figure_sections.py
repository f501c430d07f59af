"""The figures section: per experiment, figure specs drawn later from the plot data.

Which runs are drawn (:func:`drawn_runs`) is decided from ``results.csv`` alone, so that the plot
data written from the traces holds exactly the runs the figures need; which figures
(``report.figures``, :data:`~redqp.config.report_spec.FIGURE_KINDS`) decides the fields it holds
(:func:`redqp.report.plotdata.stored_fields`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import partial

from matplotlib.figure import Figure

from redqp.costs.factory import cost_direction
from redqp.report import figures, strobe
from redqp.report.blocks import Block, FigureBlock, Heading, Paragraph
from redqp.report.data import ResultsData
from redqp.report.figures import REFERENCE_METHOD
from redqp.report.plotdata import KIND_FIELDS, OPTIONAL
from redqp.report.runs import RunView
from redqp.report.videos import video_blocks
from redqp.results.metrics import has_ranges


def cost_of(runs: Sequence[RunView]) -> str:
    """The secondary cost of an experiment's runs ('' for none)."""
    return next((r.row.get("cost") for r in runs if r.row.get("cost")), "") or ""


def transient_of(runs: Sequence[RunView]) -> float:
    """The transient [s] the metrics leave out."""
    values = [float(r.values.get("transient_s", math.nan)) for r in runs]
    return next((v for v in values if not math.isnan(v)), 0.0)


def _figure_runs(data: ResultsData, experiment: str) -> list[RunView]:
    """The runs of ``experiment`` its figures show: those of its smallest sample (seed) when it sweeps one."""
    return [r for r in data.first_samples(data.of(experiment)) if r.row.get("trace")]


def drawn_runs(data: ResultsData) -> dict[str, str | None]:
    """Every drawn run, with its reference run: the pseudoinverse at the same α and swept settings."""
    out: dict[str, str | None] = {}
    swept = data.swept_columns()
    for experiment in data.experiments():
        runs = _figure_runs(data, experiment)

        def key(r: RunView) -> tuple[object, ...]:
            return (r.alpha, *(r.row.get(c, "") for c in swept))

        reference = {key(r): r.name for r in runs if r.method == REFERENCE_METHOD}
        for r in runs:
            out[r.name] = reference.get(key(r)) if r.method != REFERENCE_METHOD else None
    return out


def _strobe_caption(runs: Sequence[RunView]) -> str:
    times = strobe.strobe_times(runs)
    span = f"t = {times[0]:.3g} … {times[-1]:.3g} s" if len(times) else "no samples"
    return (
        f"The arm at {len(times)} instants of tracking time ({span}; light to dark in time), one panel per method "
        "(rows, named at the left) and α (columns), drawn in the plane named above the panels: each pose is drawn "
        "from the joint axes to the end-effector (dots) with the base as a black square. Under it the reference "
        "path (thick light grey) and the measured end-effector path (thin, the method's colour), which covers the "
        "reference wherever the task error is below the line width."
    )


def _figures(runs: Sequence[RunView]) -> dict[str, tuple[Callable[[], Figure | None], str]]:
    """Every figure kind the runs of one experiment can show: its drawing and its caption."""
    what = (
        "Position error ‖p_d − p‖ [m] (top row) and orientation error ‖ω‖ [rad], the rotation vector of R_d Rᵀ "
        "(bottom row),"
        if figures.oriented(runs)
        else "Task error norm ‖x̃‖ [m]"
    )
    out: dict[str, tuple[Callable[[], Figure | None], str]] = {
        "error": (
            partial(figures.error_figure, runs, transient_of(runs)),
            f"{what} against tracking time (log scale), one panel per α, every method (colour, "
            "dash pattern and marker); lower is better; the grey band is the transient left out of the metrics.",
        )
    }
    if any(r.method == REFERENCE_METHOD for r in runs) and any(r.method != REFERENCE_METHOD for r in runs):
        out["difference"] = (
            partial(figures.difference_figure, runs),
            "Distance in joint space from the pseudoinverse run at the same α, ‖q − q_pinv‖ [deg], log scale: "
            "methods whose curves coincide in the other figures are told apart here; differences below "
            f"{figures.DIFFERENCE_FLOOR_DEG:g}° are drawn at {figures.DIFFERENCE_FLOOR_DEG:g}° (the methods "
            "coincide to that level).",
        )
    cost = cost_of(runs)
    if cost:
        unit = str(runs[0].trace.meta.get("cost_unit", "")) if runs[0].trace is not None else ""
        pose = any(r.config is not None and r.config.robot.task == "pose" for r in runs)
        product = " (on a pose task: the product of the six singular values of [J_p; J_r])"
        out["cost"] = (
            partial(figures.cost_figure, runs, cost, unit),
            f"Secondary cost H(q) = {cost}"
            + (f" [{unit}]" if unit else "")
            + (product if pose and cost == "manipulability" else "")
            + f" against tracking time, one panel per α; {cost_direction(cost)}.",
        )
    ranged = any(r.trace is not None and has_ranges(r.trace) for r in runs)
    out["joints"] = (
        partial(figures.joints_figure, runs),
        "Joint angles [deg] against tracking time, one column per α, each panel scaled to the motion; "
        + (
            "each title gives the joint's range, whose bounds are drawn (red line, beyond it shaded) where they "
            f"lie within {figures.NEAR_BOUND_SPANS:g}× the motion's span of it: a curve in the red band is a limit "
            "violation on the plant (staying out of it is better)."
            if ranged
            else "the arm has no joint ranges in this experiment, so no bound is drawn."
        ),
    )
    out["torques"] = (
        partial(figures.torques_figure, runs),
        "Applied torques [N m] per joint, one column per α, with the motor limits (red bands, drawn when "
        "within reach); a curve flat at a band is saturating (less is better).",
    )
    if any(r.config is not None for r in runs):
        out["strobe"] = (partial(strobe.strobe_figure, runs), _strobe_caption(runs))
    return out


def _needs(run: RunView, name: str) -> bool:
    """Whether ``run``'s plot data must hold ``name``: every field, the optional ones only where the run has them."""
    if name not in OPTIONAL:
        return True
    return math.isfinite(float(run.values.get("max_orientation_error", math.nan)))  # the one optional field


def _has_fields(runs: Sequence[RunView], kind: str) -> bool:
    return all(
        name in r.trace.data for r in runs if r.trace is not None for name in KIND_FIELDS[kind] if _needs(r, name)
    )


def figures_section(data: ResultsData) -> list[Block]:
    """Per experiment, its videos (``report.video``) and the figures of ``report.figures``.

    The figures: error, difference, cost, joints, torques, strobe.
    """
    blocks: list[Block] = []
    missing: list[str] = []
    unstored: list[str] = []
    for experiment in data.experiments():
        runs = [r for r in _figure_runs(data, experiment) if r.trace is not None]
        if not runs:
            if _figure_runs(data, experiment):
                missing.append(experiment)
            continue
        blocks.append(Heading(3, experiment))
        blocks += video_blocks(data, experiment)
        available = _figures(runs)
        for kind in data.settings.figures:
            if kind not in available:
                continue
            if not _has_fields(runs, kind):
                unstored.append(f"{experiment}: {kind}")
                continue
            draw, caption = available[kind]
            blocks.append(FigureBlock(f"figures/{experiment}_{kind}.png", f"{experiment}: {kind}", caption, draw=draw))
    if not blocks and not missing and not unstored:
        return []
    intro: list[Block] = [Heading(2, "Figures")]
    samples = data.settings.samples
    if any(data.sweeps_samples(data.of(e)) for e in data.experiments()):
        intro.append(
            Paragraph(
                f"Where an experiment sweeps `{samples}`, its figures show the runs of its smallest seed only; the "
                "Monte Carlo tables cover every seed."
            )
        )
    not_drawn = (
        (
            unstored,
            "The plot data (`plotdata/`) was written for other figures; not drawn: ",
            " (run `redqp report` where the traces are to rewrite it).",
        ),
        (
            missing,
            "No plot data (`plotdata/`) and no traces for: ",
            "; their figures are not drawn (run `redqp run` again to record them).",
        ),
    )
    for names, what, remedy in not_drawn:
        if names:
            intro.append(Paragraph(what + ", ".join(f"`{name}`" for name in names) + remedy))
    return [*intro, *blocks]


__all__ = ["cost_of", "drawn_runs", "figures_section", "transient_of"]
