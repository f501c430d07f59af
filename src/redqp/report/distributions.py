r"""Distributions over seeds, not only means: quantiles, empirical CDFs and status counts.

Runs that differ only in the samples key (``seed``) form a group per experiment, method, α and
other swept settings, as in the Monte Carlo section (:mod:`redqp.report.montecarlo`). For each
metric ``y`` of ``report.distributions.metrics`` (:class:`~redqp.config.distributions.DistributionOptions`)
the section takes the group's runs that ran to the end (every status but ``diverged`` and
``error``, whose metrics cover part of a run or none) with a finite ``y``, sorted,
``y_(0) ≤ … ≤ y_(n−1)``, and gives

* the quantiles of ``report.distributions.quantiles``, linear between order statistics (numpy's
  default, Hyndman & Fan's type 7), so that ``Q(0)`` is the minimum and ``Q(1)`` the maximum:

  .. math::
      Q(p) = y_{(k)} + (h - k)\,(y_{(k+1)} - y_{(k)}), \qquad h = (n - 1)\,p,\quad k = \lfloor h \rfloor;

* the empirical CDF :math:`F(y) = \#\{i : y_i \le y\} / n`, one curve per method, on a log axis
  when the values span :data:`LOG_SPAN` or more;
* the number of the group's runs (all of them) per primary status.

Every value is shown in the unit of :data:`QUANTITIES` (lengths in m, angles in degrees).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from redqp.config.distributions import DISTRIBUTION_METRICS
from redqp.report.blocks import Block, FigureBlock, Heading, Paragraph, Table
from redqp.report.data import ResultsData, num
from redqp.report.figures import method_style, new_figure
from redqp.status import SEVERITY, RunStatus

#: Each metric the section can show: column → (what it is, unit, factor from the column's unit).
QUANTITIES: dict[str, tuple[str, str, float]] = {
    "max_error": ("largest position error after the transient", "m", 1.0),
    "rms_error": ("RMS position error after the transient", "m", 1.0),
    "final_error": ("position error at the last step", "m", 1.0),
    "cost_final": ("secondary cost H at the last step", "1", 1.0),
    "max_limit_violation": ("largest joint-range violation on the plant", "deg", 180.0 / math.pi),
    "saturation_fraction": ("tracking steps with a motor at its torque limit", "%", 100.0),
}
if tuple(QUANTITIES) != DISTRIBUTION_METRICS:  # one list of names: the config's, labelled here
    raise ImportError(f"distribution quantities {tuple(QUANTITIES)} differ from {DISTRIBUTION_METRICS}")
#: A metric whose positive values span this ratio (two decades) or more is drawn on a log axis.
LOG_SPAN = 100.0
#: Statuses whose metrics cover only part of a run (or none): counted, not in the distributions.
INCOMPLETE = frozenset({RunStatus.DIVERGED, RunStatus.ERROR})
#: The statuses in table order, ``ok`` first, then from the mildest to the most severe.
STATUS_ORDER: tuple[RunStatus, ...] = tuple(reversed(SEVERITY))


def quantiles(values: Sequence[float] | np.ndarray, probabilities: Sequence[float]) -> np.ndarray:
    """``Q(p)`` of the finite ``values`` for each ``p`` (linear between order statistics); NaN when none."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return np.full(len(probabilities), np.nan)
    return np.quantile(finite, np.asarray(probabilities, dtype=float))


def status_counts(statuses: Iterable[RunStatus]) -> dict[RunStatus, int]:
    """How many of ``statuses`` are each :class:`~redqp.status.RunStatus`, in :data:`STATUS_ORDER` (zeros kept)."""
    found = list(statuses)
    return {s: found.count(s) for s in STATUS_ORDER}


def flag_counts(flags: Iterable[frozenset[RunStatus]]) -> dict[RunStatus, int]:
    """How many runs carry each status among their flags (primary or not), in :data:`STATUS_ORDER`, ``ok`` left out."""
    found = list(flags)
    return {s: sum(s in f for f in found) for s in STATUS_ORDER if s is not RunStatus.OK}


def ecdf_steps(values: np.ndarray, left: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The empirical CDF of ``values`` as ``(x, y)`` for a post-step plot.

    ``y`` rises by ``1/n`` at each sorted value. With ``left`` (a log axis) the values ≤ 0 are
    not drawn: the curve starts at ``x = left`` at their fraction; else it starts at 0 at the
    smallest value.
    """
    ordered = np.sort(np.asarray(values, dtype=float))
    n = ordered.size
    heights = np.arange(1, n + 1) / n
    if left is None:
        return np.concatenate([ordered[:1], ordered]), np.concatenate([[0.0], heights])
    positive = ordered > 0
    start = float(np.count_nonzero(~positive)) / n if n else 0.0
    return np.concatenate([[left], ordered[positive]]), np.concatenate([[start], heights[positive]])


def probability_label(p: float) -> str:
    """A quantile column's header: ``min``, ``median``, ``max`` or ``5 %``."""
    return {0.0: "min", 0.5: "median", 1.0: "max"}.get(p, f"{100 * p:g} %")


@dataclass(frozen=True)
class Sample:
    """One group's runs over seeds: its label and, per metric, the values of the runs that ran to the end."""

    experiment: str
    alpha: float
    method: str
    statuses: tuple[RunStatus, ...]  # the primary status of each run
    flags: tuple[frozenset[RunStatus], ...]  # every status that applies to each run
    values: dict[str, np.ndarray]  # metric → finite values in the unit of QUANTITIES, sorted

    @property
    def panel(self) -> str:
        return f"{self.experiment}, α = {self.alpha:g}"

    @property
    def label(self) -> str:
        return f"{self.method} ({self.panel})"


def samples_of(table: pd.DataFrame, keys: Sequence[str], metrics: Sequence[str]) -> list[Sample]:
    """The groups of ``table`` (one row per run) over ``keys`` besides experiment, α and method.

    Groups are ordered by experiment, then α, then method, each in the order of its first run;
    swept ``keys`` other than those are appended to the method's name (``qp, k = v``).
    """
    order = {c: list(dict.fromkeys(table[c])) for c in ("experiment", "alpha", "method")}
    columns = ["experiment", "alpha", "method", *keys]
    out = []
    for key, rows in table.groupby(columns, sort=False):
        experiment, alpha, method, *rest = key
        name = str(method) + "".join(f", {k} = {v}" for k, v in zip(keys, rest, strict=True))
        done = rows[[s not in INCOMPLETE for s in rows["status"]]]
        values = {}
        for metric in metrics:
            scaled = QUANTITIES[metric][2] * done[metric].to_numpy(dtype=float)
            values[metric] = np.sort(scaled[np.isfinite(scaled)])
        out.append(Sample(str(experiment), float(alpha), name, tuple(rows["status"]), tuple(rows["flags"]), values))
    rank = {
        s.label: (order["experiment"].index(s.experiment), order["alpha"].index(s.alpha), i) for i, s in enumerate(out)
    }
    return sorted(out, key=lambda s: rank[s.label])


def _unit(metric: str) -> str:
    unit = QUANTITIES[metric][1]
    return "" if unit == "1" else f" [{unit}]"


def _log_axis(samples: Sequence[Sample], metric: str) -> float | None:
    """The left end of a log axis for ``metric`` (half its smallest positive value), or ``None`` for linear."""
    values = np.concatenate([s.values[metric] for s in samples]) if samples else np.zeros(0)
    positive = values[values > 0]
    if positive.size == 0 or positive.max() / positive.min() < LOG_SPAN:
        return None
    return 0.5 * float(positive.min())


def ecdf_figure(samples: Sequence[Sample], metric: str) -> Figure | None:
    """One panel per experiment and α, one ECDF per method; ``None`` when no run has a value."""
    if not any(s.values[metric].size for s in samples):
        return None
    panels = list(dict.fromkeys(s.panel for s in samples))
    left = _log_axis(samples, metric)
    cols = min(len(panels), 4)
    rows = math.ceil(len(panels) / cols)
    fig = new_figure(2.45 * cols + 1.6, 2.3 * rows + 0.5)
    axes = np.asarray(fig.subplots(rows, cols, sharex=True, sharey=True, squeeze=False))
    right = max(float(s.values[metric][-1]) for s in samples if s.values[metric].size)
    for k, panel in enumerate(panels):
        ax = axes[k // cols, k % cols]
        for s in (s for s in samples if s.panel == panel and s.values[metric].size):
            x, y = ecdf_steps(s.values[metric], left)
            ax.step(x, y, where="post", label=s.method, **method_style(s.method.split(",")[0]))
        ax.set_ylim(0.0, 1.02)
    if left is not None:  # shared x: set once, after every curve, or the first panel's range would stick
        axes[0, 0].set_xscale("log")
        axes[0, 0].set_xlim(left, 1.5 * right)
    for k, panel in enumerate(panels):
        ax = axes[k // cols, k % cols]
        ax.set_title(panel)
        if k // cols == rows - 1:
            ax.set_xlabel(metric + _unit(metric))
        if k % cols == 0:
            ax.set_ylabel("fraction of runs ≤ x")
    for k in range(len(panels), rows * cols):
        axes[k // cols, k % cols].set_visible(False)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right upper", frameon=False)
    return fig


def _quantile_table(samples: Sequence[Sample], metric: str, probabilities: Sequence[float]) -> Table:
    rows = []
    for s in samples:
        q = quantiles(s.values[metric], probabilities)
        rows.append((s.experiment, f"{s.alpha:g}", s.method, str(s.values[metric].size), *(num(v, ".3g") for v in q)))
    what, unit, _ = QUANTITIES[metric]
    shown = ", ".join(probability_label(p) for p in probabilities)
    return Table(
        ("experiment", "α", "method", "runs", *(probability_label(p) for p in probabilities)),
        tuple(rows),
        f"`{metric}`: the {what}{'' if unit == '1' else f' [{unit}]'}, quantiles over the seeds ({shown}) of the "
        "runs that ran to the end (column runs); linear between order statistics.",
        key_columns=3,
        align="lllr" + "r" * len(probabilities),
    )


def _who(samples: Sequence[Sample], every: Sequence[Sample]) -> str:
    """``model_10, α = 0: qp, qp_soft``, a part per panel; ``every method`` when the panel has no other."""
    parts = []
    for panel in dict.fromkeys(s.panel for s in samples):
        methods = [s.method for s in samples if s.panel == panel]
        total = sum(s.panel == panel for s in every)
        parts.append(f"{panel}: {'every method' if len(methods) == total > 1 else ', '.join(methods)}")
    return "; ".join(parts)


def _median_sentence(samples: Sequence[Sample], metric: str) -> str:
    """The lowest and the highest median, each with every group that shows it (to 3 significant digits)."""
    medians = [(num(float(np.median(s.values[metric])), ".3g"), s) for s in samples if s.values[metric].size]
    if not medians:
        return ""
    value = {text: float(text) for text, _ in medians}
    low = min(value, key=lambda t: value[t])
    high = max(value, key=lambda t: value[t])
    unit = QUANTITIES[metric][1]
    unit = "" if unit == "1" else f" {unit}"
    if low == high:
        return f"Every group has the median {low}{unit}."
    at = {t: _who([s for text, s in medians if text == t], samples) for t in (low, high)}
    return f"Medians range from {low}{unit} ({at[low]}) to {high}{unit} ({at[high]})."


def _status_table(samples: Sequence[Sample]) -> Table:
    """Runs per primary status, and per flag where a flag is also carried under a more severe status."""
    counts = [status_counts(s.statuses) for s in samples]
    flagged = [flag_counts(s.flags) for s in samples]
    shown = [st for st in STATUS_ORDER if st is RunStatus.OK or any(c[st] for c in counts)]
    hidden = [st for st in STATUS_ORDER if st not in shown and not any(f.get(st) for f in flagged)]
    extra = [st for st in flag_counts(()) if any(f[st] != c[st] for f, c in zip(flagged, counts, strict=True))]
    rows = tuple(
        (
            s.experiment,
            f"{s.alpha:g}",
            s.method,
            str(len(s.statuses)),
            *(str(c[st]) for st in shown),
            *(str(f[st]) for st in extra),
        )
        for s, c, f in zip(samples, counts, flagged, strict=True)
    )
    caption = "Runs per primary status (the most severe of a run's flags), per group of seeds"
    if extra:
        caption += (
            "; a *flagged* column counts every run that carries that flag, also under a more severe primary status"
        )
    if hidden:
        caption += f"; no run is {', '.join(f'`{st.value}`' for st in hidden)}"
    return Table(
        (
            "experiment",
            "α",
            "method",
            "runs",
            *(f"`{st.value}`" for st in shown),
            *(f"flagged `{st.value}`" for st in extra),
        ),
        rows,
        caption + ".",
        key_columns=3,
        align="lllr" + "r" * (len(shown) + len(extra)),
    )


def distributions_section(data: ResultsData) -> list[Block]:
    """Per metric: quantiles over the seeds per group, and an ECDF figure; then the runs per status."""
    samples_key = data.settings.samples
    if samples_key not in data.columns or data.table[samples_key].nunique() < 2:
        return []
    options = data.settings.distributions
    keys = [c for c in data.swept_columns() if c != samples_key]
    samples = samples_of(data.table, keys, options.metrics)
    seeds = data.table[samples_key].nunique()
    blocks: list[Block] = [
        Heading(2, "Distributions over seeds"),
        Paragraph(
            f"Runs that differ only in `{samples_key}` ({seeds} values) form a group per experiment, α and "
            "method. For each metric below, the table gives quantiles over the group's runs that ran to the end "
            "(every status but `diverged` and `error`), and the figure the empirical CDF: for each x, the fraction "
            "of the group's runs whose value is at most x, so a curve to the left is better and its spread is the "
            "seed-to-seed spread. Lengths are in m, angles in degrees, H is dimensionless."
        ),
    ]
    for metric in options.metrics:
        what, unit, _ = QUANTITIES[metric]
        left = _log_axis(samples, metric)
        axis = (
            "x on a log scale; runs with the value 0 are not drawn, their fraction is where the curve starts at "
            "the left edge"
            if left is not None
            else "x on a linear scale"
        )
        blocks += [
            Heading(3, f"{what[0].upper()}{what[1:]} (`{metric}`{_unit(metric)})"),
            Paragraph(_median_sentence(samples, metric)),
            _quantile_table(samples, metric, options.quantiles),
        ]
        if metric not in options.drawn:
            continue
        blocks.append(
            FigureBlock(
                f"figures/distribution_{metric}.png",
                f"ECDF of {metric}",
                f"Empirical CDF over the seeds of the {what}{'' if unit == '1' else f' [{unit}]'}, one curve per "
                "method (its colour, dashes and markers, so that coinciding curves stay apart), one panel per "
                f"experiment and α; {axis}; y: fraction of the runs that ran to the end whose value is at most x.",
                draw=partial(ecdf_figure, samples, metric),
            )
        )
    blocks += [Heading(3, "Runs per status"), _status_table(samples)]
    if data.notes.get("distributions"):
        blocks.append(Paragraph(f"**Why** (hand-written, `notes.md`): {data.notes['distributions']}"))
    return blocks


__all__ = [
    "INCOMPLETE",
    "LOG_SPAN",
    "QUANTITIES",
    "STATUS_ORDER",
    "Sample",
    "distributions_section",
    "ecdf_figure",
    "ecdf_steps",
    "flag_counts",
    "probability_label",
    "quantiles",
    "samples_of",
    "status_counts",
]
