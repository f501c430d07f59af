"""Trace files: a run's :class:`~redqp.simulation.trace.Trace` as a compressed ``.npz`` in ``traces/``.

A file holds one array per trace field (its recorded rows) and ``__header__``, a JSON string of
the tracking start [s], the status and its detail, the tally's summary and the run's facts
(``meta``). Files written by earlier versions load too: a status written as one string
(``"diverged: why"``) is split into status and detail, and the fields added since (the Jacobian
norm, the orientation error, the audited distance) are NaN.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from redqp.atomic import atomic_path
from redqp.errors import ResultsError
from redqp.simulation.trace import NAN_FIELDS, Trace
from redqp.status import RunStatus


def save_trace(trace: Trace, path: Path) -> None:
    """Write ``trace`` to ``path`` (``.npz``), atomically (:func:`redqp.atomic.atomic_path`)."""
    header = {
        "tracking_start": trace.tracking_start,
        "status": trace.status.value,
        "detail": trace.detail,
        "summary": trace.summary,
        "meta": trace.meta,
    }
    arrays: dict[str, np.ndarray] = {name: trace[name] for name in trace.data}
    arrays["__header__"] = np.array(json.dumps(header))
    with atomic_path(path) as tmp, tmp.open("wb") as fh:
        np.savez_compressed(fh, allow_pickle=False, **arrays)


def load_trace(path: Path) -> Trace:
    """Read a trace written by :func:`save_trace` (or an earlier version's).

    Raises:
        ResultsError: The file cannot be read as a trace, or names an unknown status.
    """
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
    for name in ("jacobian_norm", *NAN_FIELDS):  # fields recorded since some traces were written
        data.setdefault(name, np.full(length, np.nan))
    return Trace(data, length, header["tracking_start"], status, header["meta"], detail, header.get("summary", {}))
