"""The status vocabulary of a run: one word per thing that can go wrong, one meaning each.

A run carries every status that applies to it (its *flags*); its primary status is the most
severe of them, in the order of :data:`SEVERITY`. ``ok`` stands alone: a run is ``ok`` exactly
when no other status applies.
"""

from __future__ import annotations

from collections.abc import Iterable
from enum import Enum


class RunStatus(str, Enum):
    """What physically happened in a run (see :attr:`meaning`)."""

    OK = "ok"
    LOST_TRACKING = "lost_tracking"
    LIMIT_VIOLATED = "limit_violated"
    SOLVER_DEGRADED = "solver_degraded"
    COLLIDED = "collided"
    DIVERGED = "diverged"
    ERROR = "error"

    def __str__(self) -> str:
        return self.value

    @property
    def meaning(self) -> str:
        """One sentence saying when a run carries this status."""
        return _MEANINGS[self]


_MEANINGS = {
    RunStatus.OK: "tracked within tolerance, inside the ranges it promised to keep, solver healthy, to the end",
    RunStatus.LOST_TRACKING: "the largest task error after the transient exceeds metrics.tracking_tolerance",
    RunStatus.LIMIT_VIOLATED: (
        "a method that promises joint limits let the plant leave a joint range by more than metrics.limit_tolerance"
    ),
    RunStatus.SOLVER_DEGRADED: (
        "the outer loop fell back (solver failure) on more than metrics.fallback_fraction of the tracking steps"
    ),
    RunStatus.COLLIDED: (
        "on the plant, a monitored pair penetrated deeper than metrics.penetration_tolerance, or the robot "
        "touched an obstacle or itself"
    ),
    RunStatus.DIVERGED: (
        "the simulation stopped early: non-finite state, joint speed above the divergence bound, "
        "or MuJoCo reported an instability or rejected a command"
    ),
    RunStatus.ERROR: (
        "the run could not be built or simulated (no trace), or its controller raised (the trace stops there)"
    ),
}

#: Most severe first: the primary status of a run is the first of these among its flags.
SEVERITY: tuple[RunStatus, ...] = (
    RunStatus.ERROR,
    RunStatus.DIVERGED,
    RunStatus.COLLIDED,
    RunStatus.LOST_TRACKING,
    RunStatus.LIMIT_VIOLATED,
    RunStatus.SOLVER_DEGRADED,
    RunStatus.OK,
)

#: Separator of the flags in the ``flags`` column of ``results.csv``.
FLAG_SEPARATOR = ";"


def primary(flags: Iterable[RunStatus]) -> RunStatus:
    """The most severe of ``flags`` (``ok`` for none)."""
    present = set(flags)
    return next((s for s in SEVERITY if s in present), RunStatus.OK)


def format_flags(flags: Iterable[RunStatus]) -> str:
    """``flags`` in severity order, joined by :data:`FLAG_SEPARATOR` (``"ok"`` for none)."""
    present = set(flags) - {RunStatus.OK}
    return FLAG_SEPARATOR.join(s.value for s in SEVERITY if s in present) or RunStatus.OK.value


def parse_flags(text: str) -> frozenset[RunStatus]:
    """The flags written by :func:`format_flags`.

    Raises:
        ValueError: A word that is not a :class:`RunStatus`.
    """
    words = [w.strip() for w in text.split(FLAG_SEPARATOR) if w.strip()]
    return frozenset(RunStatus(w) for w in words) - {RunStatus.OK}
