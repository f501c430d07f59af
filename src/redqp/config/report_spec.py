"""The ``report:`` key of a comparison file: which sections and figure kinds its report shows.

The names live here, next to the schema that validates them, so that reading a comparison file
does not import the report (and matplotlib); :mod:`redqp.report.sections` (its section functions)
and :mod:`redqp.report.plotdata` (the fields each figure kind draws) check at import that they
match these names.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from redqp.config.distributions import DistributionOptions
from redqp.errors import ConfigError

#: The sections of a report (:mod:`redqp.report.sections`), in their default order; a section
#: with nothing to show (no seed sweep, no nominal experiment, no paper experiment) is left out.
REPORT_SECTIONS = (
    "summary",
    "status",
    "metadata",
    "execution",
    "metrics",
    "montecarlo",
    "distributions",
    "robustness",
    "claims",
    "comparison",
    "tight",
    "drive",
    "collisions",
    "figures",
)
#: Sections shown only when ``report.sections`` names them (the default list leaves them out).
OPT_IN_SECTIONS = ("execution", "distributions")
#: The figures drawn per experiment (:mod:`redqp.report.figure_sections`), in their order: the
#: task error, the joint-space distance from the pseudoinverse, the secondary cost, the joint
#: angles, the torques and the stroboscopic view of the arm.
FIGURE_KINDS = ("error", "difference", "cost", "joints", "torques", "strobe")


class ReportSpec(BaseModel):
    """What the report of a comparison shows (the ``report:`` key)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    sections: list[str] = Field(
        default_factory=lambda: [s for s in REPORT_SECTIONS if s not in OPT_IN_SECTIONS], description="in this order"
    )
    figures: list[str] = Field(
        default_factory=lambda: list(FIGURE_KINDS), description="figure kinds drawn per experiment"
    )
    nominal: str = Field("nominal", description="experiment the robustness section sets the others against")
    samples: str = Field("seed", description="swept key whose values are Monte Carlo samples")
    distributions: DistributionOptions = Field(
        default_factory=DistributionOptions, description="what the distributions section shows"
    )
    video: Literal["auto"] | list[str] | None = Field(
        None,
        description="videos in figures/: auto (one per experiment, its methods side by side) or run names and "
        "glob patterns (one video each, the runs it matches side by side); default none",
    )


def _check_names(names: Sequence[str], allowed: Sequence[str], source: str, key: str, what: str) -> None:
    for i, name in enumerate(names):
        if name not in allowed:
            raise ConfigError(f"{source}: {key}[{i}]: {name!r} is not {what}; allowed: {', '.join(allowed)}")
        if name in names[:i]:
            raise ConfigError(f"{source}: {key}[{i}]: {name!r} is listed twice; allowed: each once")


def check_report(spec: ReportSpec, source: str) -> None:
    """Refuse unknown or repeated section and figure names, and empty or repeated video entries.

    Raises:
        ConfigError: A name of ``report.sections`` or ``report.figures`` is unknown or listed twice,
            or ``report.video`` is an empty list or lists an empty or repeated entry (one line: file,
            key path, what is allowed).
    """
    _check_names(spec.sections, REPORT_SECTIONS, source, "report.sections", "a report section")
    _check_names(spec.figures, FIGURE_KINDS, source, "report.figures", "a figure kind")
    if isinstance(spec.video, list):
        if not spec.video:
            raise ConfigError(f"{source}: report.video: an empty list; allowed: auto, or run names and glob patterns")
        for i, pattern in enumerate(spec.video):
            if not pattern.strip():
                raise ConfigError(f"{source}: report.video[{i}]: an empty name; allowed: a run name or a glob pattern")
            if pattern in spec.video[:i]:
                raise ConfigError(f"{source}: report.video[{i}]: {pattern!r} is listed twice; allowed: each once")


__all__ = ["FIGURE_KINDS", "OPT_IN_SECTIONS", "REPORT_SECTIONS", "ReportSpec", "check_report"]
