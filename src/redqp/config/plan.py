"""A comparison expanded: its planned runs, each with a validated run config, in a fixed order.

:func:`redqp.config.comparison.load_plan` builds a :class:`Plan` from a comparison file (or a
single run config file); the executor runs its :class:`PlannedRun` s and resumes by
:func:`config_hash`.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from redqp.config.report_spec import ReportSpec
from redqp.config.schema import RunConfig

#: Characters a file name may not hold (replaced by ``_``).
UNSAFE = re.compile(r"[^A-Za-z0-9_.=+,-]")


@dataclass(frozen=True)
class PlannedRun:
    """One run of a comparison, validated.

    Attributes:
        name: Unique run name, e.g. ``joint_limits/qp/alpha=-20``.
        experiment: The experiment it belongs to.
        config: Its run configuration (``config.name == name``).
        params: Value of every swept key of the comparison for this run (dotted key → value).
    """

    name: str
    experiment: str
    config: RunConfig
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def file_stem(self) -> str:
        """The name as a safe file name: ``/`` → ``__``, other odd characters → ``_``."""
        return UNSAFE.sub("_", self.name.replace("/", "__"))

    @property
    def config_hash(self) -> str:
        """First 16 hex digits of the SHA-256 of the canonical JSON of the config."""
        return config_hash(self.config)


@dataclass(frozen=True)
class Plan:
    """Every run of a comparison (or of a single run config), in a deterministic order."""

    source: Path
    name: str
    description: str
    runs: tuple[PlannedRun, ...]
    swept: tuple[str, ...] = ()
    is_comparison: bool = True
    report: ReportSpec = field(default_factory=ReportSpec)

    def names(self) -> list[str]:
        return [r.name for r in self.runs]


def config_hash(config: RunConfig) -> str:
    """First 16 hex digits of the SHA-256 of the config's canonical JSON."""
    text = json.dumps(config.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


__all__ = ["UNSAFE", "Plan", "PlannedRun", "config_hash"]
