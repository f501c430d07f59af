"""The options of the report's distributions section (the ``report.distributions`` key).

The section (:mod:`redqp.report.distributions`) shows, per group of runs that differ only in
their seed, the distribution of each metric over the seeds: quantiles, an empirical CDF and the
count of runs per status. Example::

    report:
      sections: [summary, distributions]
      distributions:
        metrics: [max_error, rms_error, cost_final, max_limit_violation]
        figures: [max_error, max_limit_violation]   # the metrics drawn as ECDFs (default: all)
        quantiles: [0, 0.05, 0.5, 0.95, 1]    # 0: min, 0.5: median, 1: max

A metric is a column of ``results.csv``; :data:`DISTRIBUTION_METRICS` lists those the section
knows how to label (its unit and scale live with the section).
"""

from __future__ import annotations

import itertools
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator

#: The results.csv columns the distributions section can show.
DISTRIBUTION_METRICS = (
    "max_error",
    "rms_error",
    "final_error",
    "cost_final",
    "max_limit_violation",
    "saturation_fraction",
)
Probability = Annotated[float, Field(ge=0.0, le=1.0)]


class DistributionOptions(BaseModel):
    """What the distributions section shows: which metrics, which of them as figures, which quantiles."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    metrics: list[Literal[DISTRIBUTION_METRICS]] = Field(  # type: ignore[valid-type]
        default_factory=lambda: ["max_error", "rms_error", "cost_final", "max_limit_violation"],
        min_length=1,
        description="results.csv columns, one quantile table each, in this order",
    )
    figures: list[Literal[DISTRIBUTION_METRICS]] | None = Field(  # type: ignore[valid-type]
        None, description="the metrics drawn as an ECDF figure, each one of metrics (default: every metric)"
    )
    quantiles: list[Probability] = Field(
        default_factory=lambda: [0.0, 0.05, 0.5, 0.95, 1.0],
        min_length=1,
        description="probabilities p of the quantile columns (0: min, 0.5: median, 1: max), increasing",
    )

    @field_validator("metrics", "figures")
    @classmethod
    def _distinct(cls, metrics: list[str] | None) -> list[str] | None:
        repeated = sorted({m for m in metrics if metrics.count(m) > 1}) if metrics else []
        if repeated:
            raise ValueError(f"{repeated[0]!r} is listed twice; allowed: each metric once")
        return metrics

    @field_validator("figures")
    @classmethod
    def _figures_of_metrics(cls, figures: list[str] | None, info: ValidationInfo) -> list[str] | None:
        metrics = info.data.get("metrics")
        extra = [m for m in figures or () if metrics is not None and m not in metrics]
        if extra:
            raise ValueError(f"{extra[0]!r} is not one of metrics; allowed: {', '.join(metrics or ())}")
        return figures

    @field_validator("quantiles")
    @classmethod
    def _increasing(cls, quantiles: list[float]) -> list[float]:
        for low, high in itertools.pairwise(quantiles):
            if high <= low:
                raise ValueError(f"{high:g} follows {low:g}; allowed: probabilities in increasing order")
        return quantiles

    @property
    def drawn(self) -> list[str]:
        """The metrics drawn as ECDF figures: ``figures``, or every metric when it is not given."""
        return list(self.metrics if self.figures is None else self.figures)


__all__ = ["DISTRIBUTION_METRICS", "DistributionOptions"]
