"""One run as the report sees it: its row of ``results.csv``, typed, and its plot data."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from redqp.config.schema import RunConfig
from redqp.report.plotdata import RunSummary
from redqp.simulation.trace import Trace
from redqp.status import RunStatus


@dataclass
class RunView:
    """One run as the report sees it: its row of ``results.csv`` and its plot data (if any).

    ``row`` is the CSV text of its row, ``values`` the same row typed by
    :func:`redqp.results.table.read_table`; ``trace`` is the decimated trace of
    :mod:`redqp.report.plotdata` (tracking rows only), ``summary`` what the tables take from the
    full trace.
    """

    name: str
    experiment: str
    method: str
    alpha: float
    row: dict[str, str]
    trace: Trace | None = None
    config: RunConfig | None = field(default=None, repr=False)
    summary: RunSummary | None = None
    values: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def status(self) -> RunStatus:
        """The primary status (from the typed table)."""
        return RunStatus(self.values.get("status", RunStatus.OK))

    @property
    def flags(self) -> frozenset[RunStatus]:
        """Every status that applies (empty for ``ok``)."""
        return frozenset(self.values.get("flags", frozenset()))

    @property
    def detail(self) -> str:
        """What happened, when not ``ok`` (empty otherwise)."""
        return str(self.values.get("detail", ""))

    @property
    def label(self) -> str:
        return f"{self.method}, α = {self.alpha:g}"


__all__ = ["RunView"]
