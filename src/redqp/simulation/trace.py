"""The per-step record of one run, preallocated and stored as a compressed ``.npz``.

A trace keeps every ``every``-th control step (``trace.every`` of the run config, 1 by default);
the run's exact statistics over *every* step are kept alongside in :attr:`Trace.summary`, filled
by a :class:`StepTally` while the run goes, so that metrics do not depend on the decimation.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from redqp.errors import ResultsError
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

#: Tolerance on the sample times [s] when splitting a run at the transient.
TIME_TOLERANCE = 1e-9


class StepTally:
    """Exact statistics of a run over every tracking step, accumulated one step at a time.

    Steps at tracking time ``t − t_track ≥ transient`` are *steady*; the error statistics cover
    those only, everything else covers the whole tracking phase. The orientation error [rad] of a
    pose task is counted like the position error; without orientation its statistics stay NaN
    and :meth:`add` does no work for it. :meth:`as_dict` is the :attr:`Trace.summary` read by
    :func:`redqp.results.metrics.compute_metrics`.

    Args:
        tracking_start: Time [s] at which tracking starts.
        transient: Tracking time [s] excluded from the error statistics.
        orientation: Whether the task has an orientation error to count.
    """

    __slots__ = (
        "cost_final",
        "cost_initial",
        "error_final",
        "error_initial",
        "error_max",
        "error_sum_sq",
        "failed",
        "jacobian_norm_max",
        "limit_violation_max",
        "orientation",
        "orientation_final",
        "orientation_initial",
        "orientation_max",
        "orientation_sum_sq",
        "saturated",
        "steady_from",
        "steady_steps",
        "tracking_start",
        "tracking_steps",
        "transient",
        "velocity_error_sq_final",
        "velocity_error_sq_initial",
    )

    def __init__(self, tracking_start: float, transient: float, orientation: bool = False) -> None:
        self.tracking_start = tracking_start
        self.orientation = orientation
        self.transient = transient
        self.steady_from = tracking_start + transient - TIME_TOLERANCE
        self.tracking_steps = self.steady_steps = self.saturated = self.failed = 0
        self.error_sum_sq = self.error_max = self.limit_violation_max = self.jacobian_norm_max = 0.0
        self.error_initial = self.error_final = self.cost_initial = self.cost_final = float("nan")
        self.velocity_error_sq_initial = self.velocity_error_sq_final = float("nan")
        self.orientation_initial = self.orientation_final = float("nan")
        self.orientation_sum_sq = self.orientation_max = 0.0 if orientation else float("nan")

    def add(
        self,
        t: float,
        error: float,
        cost: float,
        violation: float,
        saturated: bool,
        failed: bool,
        jnorm: float,
        velocity_error_sq: float,
        orientation_error: float = float("nan"),
    ) -> None:
        """Count one tracking step at time ``t`` [s] (call for tracking steps only, in order).

        Args:
            t: Time [s].
            error: Position error norm ``‖x̃_p‖`` [m].
            cost: ``H(q)``.
            violation: Joint-range violation [rad].
            saturated: Whether a motor saturated.
            failed: Whether the outer loop fell back.
            jnorm: ``‖J(q)‖₂``.
            velocity_error_sq: ``‖v_d − q̇‖²`` [rad²/s²].
            orientation_error: Orientation error norm ``‖x̃_o‖`` [rad] (read only with ``orientation``).
        """
        if self.tracking_steps == 0:
            self.cost_initial = cost
            self.error_initial = error
            self.velocity_error_sq_initial = velocity_error_sq
        self.tracking_steps += 1
        self.cost_final = cost
        self.error_final = error
        self.velocity_error_sq_final = velocity_error_sq
        if t >= self.steady_from:
            self.steady_steps += 1
            self.error_sum_sq += error * error
            if error > self.error_max:
                self.error_max = error
            if self.orientation:
                self.orientation_sum_sq += orientation_error * orientation_error
                if orientation_error > self.orientation_max:
                    self.orientation_max = orientation_error
        if self.orientation:
            if self.tracking_steps == 1:
                self.orientation_initial = orientation_error
            self.orientation_final = orientation_error
        if violation > self.limit_violation_max:
            self.limit_violation_max = violation
        if jnorm > self.jacobian_norm_max:
            self.jacobian_norm_max = jnorm
        self.saturated += saturated
        self.failed += failed

    def as_dict(self) -> dict[str, float]:
        """The statistics by name (counts as floats, for the trace's JSON header)."""
        settings = ("steady_from", "orientation")
        return {name: float(getattr(self, name)) for name in self.__slots__ if name not in settings}


def allocate_fields(steps: int, n: int, m: int, coord_dim: int, batch: tuple[int, ...] = ()) -> dict[str, FloatArray]:
    """The arrays of :data:`FIELDS` for ``steps`` rows, zeroed (NaN for :data:`NAN_FIELDS`).

    Each field is ``(*batch, steps, *shape)``: ``batch = (B,)`` holds the rows of ``B`` runs, one
    run's rows contiguous (the lockstep engine's traces, split per run afterwards).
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
    ``summary`` holds the :class:`StepTally` of the run (empty for a trace assembled by hand).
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

    def save(self, path: Path) -> None:
        """Write atomically (temporary file + rename) to ``path`` (``.npz``)."""
        header = {
            "tracking_start": self.tracking_start,
            "status": self.status.value,
            "detail": self.detail,
            "summary": self.summary,
            "meta": self.meta,
        }
        arrays: dict[str, np.ndarray] = {name: self[name] for name in self.data}
        arrays["__header__"] = np.array(json.dumps(header))
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez_compressed(fh, allow_pickle=False, **arrays)
            os.chmod(tmp, 0o644)  # mkstemp creates 0600; traces are ordinary result files
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    @classmethod
    def load(cls, path: Path) -> Trace:
        """Read a trace written by :meth:`save`."""
        try:
            with np.load(path, allow_pickle=False) as npz:
                header = json.loads(str(npz["__header__"]))
                data = {name: npz[name] for name in npz.files if name != "__header__"}
        except (OSError, ValueError, KeyError) as exc:
            raise ResultsError(f"trace {str(path)!r} cannot be read: {exc}") from exc
        length = len(data["t"])
        # traces written before the status vocabulary hold "<status>: <detail>" in one string
        word, _, detail = str(header["status"]).partition(": ")
        try:
            status = RunStatus(word)
        except ValueError:
            raise ResultsError(f"trace {str(path)!r} has an unknown status {word!r}") from None
        detail = header.get("detail", detail)
        if "jacobian_norm" not in data:
            data["jacobian_norm"] = np.full(length, np.nan)
        for name in NAN_FIELDS:  # traces written before the orientation error or the distance was recorded
            data.setdefault(name, np.full(length, np.nan))
        return cls(data, length, header["tracking_start"], status, header["meta"], detail, header.get("summary", {}))
