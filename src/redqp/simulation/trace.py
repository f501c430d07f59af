"""The per-step record of one run, preallocated and stored as a compressed ``.npz``."""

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

FloatArray = NDArray[np.float64]

#: Per-step fields: name -> (shape suffix in terms of n, m, c = coord_dim), unit, meaning.
FIELDS: dict[str, tuple[str, str, str]] = {
    "t": ("", "s", "time"),
    "q": ("n", "rad", "measured joint positions"),
    "qd": ("n", "rad/s", "measured joint velocities"),
    "x": ("c", "m", "end-effector task coordinates"),
    "x_d": ("c", "m", "reference task coordinates"),
    "error_norm": ("", "m", "task error norm ‖x̃‖"),
    "cost": ("", "cost unit", "secondary cost H(q)"),
    "v_d": ("n", "rad/s", "outer-loop command"),
    "tau_cmd": ("n", "N m", "commanded torque"),
    "tau_applied": ("n", "N m", "applied (saturated) torque"),
    "saturated": ("", "bool", "any motor saturated"),
    "solve_time": ("", "s", "outer-loop compute time"),
    "failed": ("", "bool", "outer loop fell back"),
    "slack": ("", "m/s", "task slack norm (qp_slack)"),
    "limit_violation": ("", "rad", "largest joint-range violation on the plant"),
}


@dataclass
class Trace:
    """Arrays of one run, one row per control step, plus run metadata.

    ``tracking_start`` [s] is when the two-loop controller took over (after any approach phase);
    ``status`` is ``"ok"`` or says why the run ended early (rows after ``length`` are dropped).
    """

    data: dict[str, FloatArray]
    length: int = 0
    tracking_start: float = 0.0
    status: str = "ok"
    meta: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def allocate(cls, steps: int, n: int, m: int, coord_dim: int) -> Trace:
        """Zeroed arrays for ``steps`` rows."""
        sizes = {"": (), "n": (n,), "m": (m,), "c": (coord_dim,)}
        data = {
            name: np.zeros((steps, *sizes[shape]), dtype=bool if unit == "bool" else float)
            for name, (shape, unit, _) in FIELDS.items()
        }
        return cls(data=data)

    def __getitem__(self, name: str) -> FloatArray:
        return self.data[name][: self.length]

    def tracking(self) -> NDArray[np.bool_]:
        """Mask of the rows recorded while the two-loop controller was tracking."""
        return self["t"] >= self.tracking_start - 1e-12

    def save(self, path: Path) -> None:
        """Write atomically (temporary file + rename) to ``path`` (``.npz``)."""
        header = {"tracking_start": self.tracking_start, "status": self.status, "meta": self.meta}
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
        return cls(data, length, header["tracking_start"], header["status"], header["meta"])
