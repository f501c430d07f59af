r"""Monte Carlo over seeds, from ``results.csv`` alone.

**Monte Carlo.** Runs that differ only in their ``seed`` (a ``seed`` grid axis: model errors drawn
per body, sensor noise) form a group per experiment, method, α and other swept settings. For each
metric ``y`` of the ``n`` runs of a group that ran to the end (every status but ``diverged`` and
``error``: a run that lost tracking or left a range is a result to average, not a failure) the
report gives the mean and the 95 %
Student-t confidence interval of the mean:

.. math::
    \bar y \pm t_{0.975,\,n-1}\,\frac{s}{\sqrt n}, \qquad
    s^2 = \frac{1}{n-1}\sum_i (y_i - \bar y)^2

(no interval when ``n = 1``: a deterministic scenario runs once). Runs that diverged or raised are
counted, not averaged: their metrics cover only part of the run, or none.

The robustness section against a nominal experiment is :mod:`redqp.report.robustness`.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from redqp.report.blocks import Block, Heading, Paragraph, Table
from redqp.report.runs import RunView
from redqp.status import SEVERITY, RunStatus

#: The swept key whose values are Monte Carlo samples.
SEED = "seed"
#: Statuses whose metrics cover only part of a run (or none): counted, never averaged.
_INCOMPLETE = frozenset({RunStatus.DIVERGED, RunStatus.ERROR})
#: The experiment the others are compared with in the robustness section.
NOMINAL = "nominal"
#: Below this ratio between the largest and the smallest method ratio, methods "degrade alike".
ALIKE = 1.05
#: A plant within this much of its joint range [deg] counts as respecting it.
LIMIT_TOLERANCE_DEG = 0.1
#: The metrics aggregated: column → (label, unit, scale for display, format).
METRICS: dict[str, tuple[str, str, float, str]] = {
    "rms_error": ("RMS error", "m", 1.0, ".3g"),
    "max_error": ("max error", "m", 1.0, ".3g"),
    "cost_final": ("H final", "", 1.0, ".4g"),
    "max_limit_violation": ("max limit violation", "deg", 180.0 / math.pi, ".3g"),
    "saturation_fraction": ("saturated", "%", 100.0, ".3g"),
}


def t_quantile_975(df: int) -> float:
    """``t_{0.975, df}``, the two-sided 95 % quantile of Student's t with ``df`` degrees of freedom (scipy)."""
    if df < 1:
        raise ValueError(f"degrees of freedom must be >= 1, got {df}")
    from scipy import stats  # half a second to import: only for reports with Monte Carlo groups

    return float(stats.t.ppf(0.975, df))


@dataclass(frozen=True)
class Estimate:
    """Mean and 95 % confidence half-width of one metric over ``n`` runs (half-width NaN if n < 2)."""

    n: int
    mean: float
    half_width: float

    @classmethod
    def of(cls, values: Sequence[float]) -> Estimate:
        finite = np.array([v for v in values if math.isfinite(v)], dtype=float)
        n = int(finite.size)
        if n == 0:
            return cls(0, math.nan, math.nan)
        if n == 1:
            return cls(1, float(finite[0]), math.nan)
        half = t_quantile_975(n - 1) * float(np.std(finite, ddof=1)) / math.sqrt(n)
        return cls(n, float(np.mean(finite)), half)

    @property
    def low(self) -> float:
        return self.mean - (0.0 if math.isnan(self.half_width) else self.half_width)

    @property
    def high(self) -> float:
        return self.mean + (0.0 if math.isnan(self.half_width) else self.half_width)


@dataclass(frozen=True)
class Group:
    """The runs of one experiment, method, α and other settings, over seeds."""

    experiment: str
    method: str
    alpha: float
    settings: tuple[tuple[str, str], ...]  # swept settings other than method, α and seed
    runs: tuple[RunView, ...]

    @property
    def completed(self) -> list[RunView]:
        """The runs that ran to the end: every status but ``diverged`` and ``error``."""
        return [r for r in self.runs if r.status not in _INCOMPLETE]

    def estimate(self, column: str) -> Estimate:
        """Mean and 95 % interval of ``column`` over :attr:`completed` (in the unit of :data:`METRICS`).

        The values are the typed ones of :func:`redqp.results.table.read_table` (NaN, left out, for
        an empty cell or a column the table does not have).
        """
        scale = METRICS[column][2] if column in METRICS else 1.0
        return Estimate.of([scale * float(r.values.get(column, math.nan)) for r in self.completed])

    @property
    def label(self) -> str:
        extra = "".join(f", {k} = {v}" for k, v in self.settings)
        return f"{self.method}, α = {self.alpha:g}{extra}"


def _settings_columns(columns: Sequence[str], store_columns: set[str], samples: str) -> list[str]:
    return [c for c in columns if c not in store_columns and c != samples]


def group_runs(
    runs: Sequence[RunView], columns: Sequence[str], store_columns: set[str], samples: str = SEED
) -> list[Group]:
    """The groups of runs that differ only in the ``samples`` key (``seed``), in the order of their first run."""
    keys = _settings_columns(columns, store_columns, samples)
    order: dict[tuple[str, str, float, tuple[tuple[str, str], ...]], list[RunView]] = {}
    for run in runs:
        settings = tuple((k, run.row.get(k, "")) for k in keys)
        order.setdefault((run.experiment, run.method, run.alpha, settings), []).append(run)
    return [Group(e, m, a, s, tuple(rs)) for (e, m, a, s), rs in order.items()]


def has_seed_axis(runs: Sequence[RunView], columns: Sequence[str], samples: str = SEED) -> bool:
    """Whether ``samples`` (``seed``) is swept: a column of results.csv with more than one value."""
    return samples in columns and len({r.row.get(samples) for r in runs}) > 1


def fmt(value: float, spec: str) -> str:
    """``value`` formatted with ``spec``, an em dash for NaN."""
    if math.isnan(value):
        return "—"
    return "0" if value == 0 else format(value, spec)


def _cell(estimate: Estimate, spec: str) -> str:
    if estimate.n == 0:
        return "—"
    if math.isnan(estimate.half_width) or estimate.half_width == 0:  # one run, or every seed the same
        return fmt(estimate.mean, spec)
    return f"{fmt(estimate.mean, spec)} ± {fmt(estimate.half_width, '.2g')}"


def status_cell(group: Group) -> str:
    """The runs of ``group`` that ran to the end out of all, and how many carry each status but ``ok``."""
    counts = Counter(str(r.row.get("status", "")) for r in group.runs if r.row.get("status") != RunStatus.OK.value)
    text = f"{len(group.completed)}/{len(group.runs)}"
    others = [f"{counts[s.value]} {s.value}" for s in SEVERITY if counts.get(s.value)]
    return f"{text} ({', '.join(others)})" if others else text


def monte_carlo_section(groups: Sequence[Group], seeds: int, samples: str = SEED) -> list[Block]:
    """One table per experiment: per group, the runs averaged and each metric's mean ± 95 % half-width."""
    headers = (
        "method",
        "α",
        "runs averaged (not ok)",
        *(f"{label} [{unit}]" if unit else label for label, unit, _, _ in METRICS.values()),
    )
    blocks: list[Block] = [
        Heading(2, "Monte Carlo over seeds"),
        Paragraph(
            f"Runs that differ only in `{samples}` ({seeds} values in this comparison) are grouped per experiment, "
            "method and α. Each cell is the mean over the group's runs that ran to the end (all but `diverged` and "
            "`error`; the statuses of those that are not `ok` are counted in the first column) ± the half-width "
            "of the 95 % confidence interval of that mean (Student t, n − 1 degrees of freedom). A value without "
            "an interval comes from one run: the experiment has no seed sweep because nothing in it is random. "
            "The seed draws the random model errors (`inner.perturbation.random`) and the sensor noise; the same "
            "seed gives the same run."
        ),
    ]
    for experiment in dict.fromkeys(g.experiment for g in groups):
        rows: list[tuple[str, ...]] = []
        for g in (g for g in groups if g.experiment == experiment):
            cells = [_cell(g.estimate(c), spec) for c, (_, _, _, spec) in METRICS.items()]
            name = g.method + "".join(f", {k} = {v}" for k, v in g.settings)
            rows.append((name, f"{g.alpha:g}", status_cell(g), *cells))
        blocks += [
            Heading(3, experiment),
            Table(
                headers,
                tuple(rows),
                "Mean ± 95 % half-width over seeds; lower is better for errors, limit violation (0: the plant stayed "
                "in its joint ranges) and saturation; H is the secondary cost (lower is farther from the limits).",
            ),
        ]
    return blocks


__all__ = [
    "ALIKE",
    "LIMIT_TOLERANCE_DEG",
    "METRICS",
    "NOMINAL",
    "SEED",
    "Estimate",
    "Group",
    "fmt",
    "group_runs",
    "has_seed_axis",
    "monte_carlo_section",
    "status_cell",
    "t_quantile_975",
]
