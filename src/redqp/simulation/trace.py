"""The per-step record of one run, preallocated and stored as a compressed ``.npz``.

A trace keeps every ``every``-th control step (``trace.every`` of the run config, 1 by default);
the run's exact statistics over *every* step are kept alongside in :attr:`Trace.summary`, filled
by a :class:`~redqp.simulation.tally.Tally` while the run goes, so that metrics do not depend on the decimation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from redqp.status import RunStatus

FloatArray = NDArray[np.float64]

#: Per-step fields: name -> (shape suffix in terms of n, m, c = coord_dim), unit, meaning.
FIELDS: dict[str, tuple[str, str, str]] = {
    "t": ("", "s", "time"),
    "q": ("n", "rad", "measured joint positions"),
    "qd": ("n", "rad/s", "measured joint velocities"),
    "x": ("c", "m", "end-effector task coordinates"),
    "x_d": ("c", "m", "reference task coordinates"),
    "error_norm": ("", "m", "position error norm ‖x̃_p‖ (the whole ‖x̃‖ for position tasks)"),
    "orientation_error": ("", "rad", "orientation error norm ‖x̃_o‖ (rotation vector; NaN without orientation)"),
    "cost": ("", "cost unit", "secondary cost H(q)"),
    "v_d": ("n", "rad/s", "outer-loop command"),
    "tau_cmd": ("n", "N m", "commanded torque"),
    "tau_applied": ("n", "N m", "applied (saturated) torque"),
    "saturated": ("", "bool", "any motor saturated"),
    "solve_time": ("", "s", "outer-loop compute time"),
    "failed": ("", "bool", "outer loop fell back"),
    "slack": ("", "m/s", "task slack norm (qp_slack)"),
    "limit_violation": ("", "rad", "largest joint-range violation on the plant"),
    "jacobian_norm": ("", "m/rad", "spectral norm ‖J(q)‖₂ of the task Jacobian"),
    "min_distance": ("", "m", "smallest signed distance of the audited pairs over the period (NaN: not audited)"),
}

#: Per-step fields that stay NaN unless the task writes them (tasks without orientation never do).
NAN_FIELDS = ("orientation_error", "min_distance")


def allocate_fields(steps: int, n: int, m: int, coord_dim: int, batch: tuple[int, ...] = ()) -> dict[str, FloatArray]:
    """The arrays of :data:`FIELDS` for ``steps`` rows, zeroed (NaN for :data:`NAN_FIELDS`).

    Each field is ``(*batch, steps, *shape)``: ``batch = (B,)`` holds the rows of ``B`` runs, one
    run's rows contiguous (the batched engine's traces, split per run afterwards).
    """
    sizes = {"": (), "n": (n,), "m": (m,), "c": (coord_dim,)}
    data = {
        name: np.zeros((*batch, steps, *sizes[shape]), dtype=bool if unit == "bool" else float)
        for name, (shape, unit, _) in FIELDS.items()
    }
    for name in NAN_FIELDS:
        data[name].fill(np.nan)
    return data


@dataclass
class Trace:
    """Arrays of one run, one row per control step, plus run metadata.

    ``tracking_start`` [s] is when the two-loop controller took over (after any approach phase);
    ``status`` is :attr:`RunStatus.OK`, or :attr:`~RunStatus.DIVERGED` / :attr:`~RunStatus.ERROR`
    when the run ended early, with ``detail`` saying why (rows after ``length`` are dropped);
    ``summary`` holds the :class:`~redqp.simulation.tally.Tally` of the run (empty for a trace assembled by hand).
    """

    data: dict[str, FloatArray]
    length: int = 0
    tracking_start: float = 0.0
    status: RunStatus = RunStatus.OK
    meta: dict[str, Any] = field(default_factory=dict)
    detail: str = ""
    summary: dict[str, float] = field(default_factory=dict)

    @classmethod
    def allocate(cls, steps: int, n: int, m: int, coord_dim: int) -> Trace:
        """Zeroed arrays for ``steps`` rows (NaN for :data:`NAN_FIELDS`)."""
        return cls(data=allocate_fields(steps, n, m, coord_dim))

    @staticmethod
    def row_bytes(n: int, m: int, coord_dim: int) -> int:
        """Memory of one row [bytes]: 8 per float, 1 per bool."""
        sizes = {"": 1, "n": n, "m": m, "c": coord_dim}
        return sum(sizes[shape] * (1 if unit == "bool" else 8) for shape, unit, _ in FIELDS.values())

    def __getitem__(self, name: str) -> FloatArray:
        return self.data[name][: self.length]

    def tracking(self) -> NDArray[np.bool_]:
        """Mask of the rows recorded while the two-loop controller was tracking."""
        return self["t"] >= self.tracking_start - 1e-12
