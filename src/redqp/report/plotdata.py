"""What the report's figures need from the traces, decimated and small enough to commit.

The full traces (``DIR/traces/*.npz``, one row per control step) are not committed. The report
draws its figures from ``DIR/plotdata/`` instead, which it writes from the traces whenever they
are present, so that a clone holding ``results.csv``, ``metadata.json`` and ``plotdata/`` alone
redraws the same figures byte for byte:

    DIR/plotdata/runs.json       per run (every row of results.csv that has a trace): the trace's
                                 status, the joint names, the plant's joint range reached during
                                 tracking (min/max of q [rad]), the joint-range violation at the
                                 first tracking step [rad] and the plant's drive records (each
                                 distinct list stored once, the runs refer to it by index)
    DIR/plotdata/<stem>.npz      per drawn run: the tracking rows of the fields the report's
                                 figure kinds draw (:func:`stored_fields`; types: :data:`STORED`),
                                 every :func:`stride`-th row, and the trace metadata the figures
                                 use (joint names and ranges, torque limits, cost unit, config)
    DIR/plotdata/report.json     the comparison's ``report:`` settings (sections, nominal)

Both are written deterministically (sorted JSON keys; zip entries with a fixed date), so writing
them twice from the same traces gives the same bytes.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from redqp.atomic import atomic_write
from redqp.config.report_spec import FIGURE_KINDS
from redqp.errors import ResultsError
from redqp.results.traces import load_trace
from redqp.simulation.trace import Trace

#: The per-step fields of a trace the figures draw, with the type they are stored as: float16
#: (3 significant digits: 0.1° at 2.6 rad, 0.25 mm at 0.3 m, below a pixel of the figures) for
#: what is drawn on a linear scale, float32 for time and for what is drawn on a log scale. Each
#: array is stored as byte planes (:func:`byte_planes`), which deflate better.
FIELDS: dict[str, type[np.floating[Any]]] = {
    "t": np.float32,
    "q": np.float16,
    "x": np.float16,
    "x_d": np.float16,
    "error_norm": np.float32,
    "orientation_error": np.float32,
    "cost": np.float32,
    "tau_applied": np.float16,
    "min_distance": np.float32,
}
#: Fields stored only for the runs that have them: a pose task's orientation error (NaN otherwise).
OPTIONAL = ("orientation_error",)
#: The stored fields: :data:`FIELDS` and ``q_diff``, ‖q − q_ref‖ [rad] against the reference run
#: (the pseudoinverse at the same α), computed at full resolution; NaN where there is none.
STORED: dict[str, type[np.floating[Any]]] = {**FIELDS, "q_diff": np.float32}
#: The stored fields each figure kind draws against ``t`` (:data:`redqp.config.report_spec.FIGURE_KINDS`).
KIND_FIELDS: dict[str, tuple[str, ...]] = {
    "error": ("error_norm", "orientation_error"),
    "difference": ("q_diff",),
    "cost": ("cost",),
    "joints": ("q",),
    "torques": ("tau_applied",),
    "strobe": ("q", "x", "x_d"),
}
if tuple(KIND_FIELDS) != FIGURE_KINDS:  # one list of kinds: the config's, checked where their fields are
    raise ImportError(f"figure kinds {tuple(KIND_FIELDS)} differ from FIGURE_KINDS {FIGURE_KINDS}")
#: The trace metadata the figures and tables use (the drive records are in the summaries).
META_KEYS = ("joint_names", "lower", "upper", "torque_limits", "cost_unit", "config")
#: At most this many rows per drawn run: one per about 1.7 pixels across a figure panel (the
#: ~340 pixels of a 2.9-inch panel's axes at 150 dpi).
MAX_POINTS = 200
#: Folder of the plot data inside a results folder.
FOLDER = "plotdata"
_SUMMARY = "runs.json"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


#: Fields stored whatever the figure kinds, for the sections that draw them, and only for the runs
#: that recorded them (not all NaN): the collisions section's distance (audited runs).
SECTION_FIELDS = ("min_distance",)


def stored_fields(kinds: Iterable[str]) -> tuple[str, ...]:
    """The fields of :data:`STORED` that figures of ``kinds`` (and :data:`SECTION_FIELDS`) draw, ``t`` first.

    In :data:`STORED` order.
    """
    wanted = {"t", *SECTION_FIELDS, *(name for kind in kinds for name in KIND_FIELDS[kind])}
    return tuple(name for name in STORED if name in wanted)


def stride(rows: int) -> int:
    """The decimation stride for ``rows`` tracking rows: ``ceil(rows / MAX_POINTS)``, at least 1."""
    return max(1, math.ceil(rows / MAX_POINTS))


@dataclass(frozen=True)
class RunSummary:
    """What the report's tables take from one run's full trace.

    Attributes:
        status: The trace's status (``"ok"`` or why it ended early).
        joint_names: Names of the arm's joints, in trace column order.
        q_min: Smallest joint angle of each joint during tracking [rad].
        q_max: Largest joint angle of each joint during tracking [rad].
        start_violation: Largest joint-range violation at the first tracking step [rad].
        drive: The plant's drive records (what replaced each joint's actuator), if recorded.
    """

    status: str
    joint_names: tuple[str, ...]
    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    start_violation: float
    drive: tuple[dict[str, Any], ...] = field(default=())

    @classmethod
    def of(cls, trace: Trace) -> RunSummary:
        mask = trace.tracking()
        q = trace["q"][mask]
        violation = trace["limit_violation"][mask]
        names = trace.meta.get("joint_names") or [f"q{i + 1}" for i in range(trace["q"].shape[1])]
        drive = trace.meta.get("drive") or ()
        return cls(
            status=trace.status,
            joint_names=tuple(str(n) for n in names),
            q_min=tuple(float(v) for v in q.min(axis=0)) if len(q) else (),
            q_max=tuple(float(v) for v in q.max(axis=0)) if len(q) else (),
            start_violation=float(violation[0]) if len(violation) else 0.0,
            drive=tuple(dict(d) for d in drive),
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "joint_names": list(self.joint_names),
            "q_min": list(self.q_min),
            "q_max": list(self.q_max),
            "start_violation": self.start_violation,
            "drive": list(self.drive),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> RunSummary:
        return cls(
            status=str(data["status"]),
            joint_names=tuple(data["joint_names"]),
            q_min=tuple(float(v) for v in data["q_min"]),
            q_max=tuple(float(v) for v in data["q_max"]),
            start_violation=float(data["start_violation"]),
            drive=tuple(dict(d) for d in data.get("drive") or ()),
        )


def _cast(values: np.ndarray, kind: type[np.floating[Any]]) -> np.ndarray:
    """``values`` as ``kind``, or as float32 where ``kind`` cannot hold them (a diverging run's huge values)."""
    finite = values[np.isfinite(values)]
    if finite.size and float(np.max(np.abs(finite))) > float(np.finfo(kind).max):
        kind = np.float32
    return np.asarray(values, dtype=kind)


def decimate(trace: Trace, reference: Trace | None = None, fields: Iterable[str] = tuple(STORED)) -> Trace:
    """The tracking rows of ``trace``, every :func:`stride`-th, of ``fields`` (names in :data:`STORED`).

    ``q_diff`` is ‖q − q_ref‖ [rad] against ``reference`` row for row over their common tracking
    steps (NaN beyond them, or everywhere without a reference). Each field is cast to its type in
    :data:`STORED` (float32 instead of float16 when its values exceed the float16 range); an
    :data:`OPTIONAL` field that is NaN throughout (a task without orientation) is left out. The
    result is a :class:`Trace` whose every row is tracking.
    """
    mask = trace.tracking()
    rows = int(np.count_nonzero(mask))
    sparse = (*OPTIONAL, *SECTION_FIELDS)  # kept only where the run recorded them (not all NaN)
    names = [
        n
        for n in STORED
        if n in set(fields) and (n not in sparse or (n in trace.data and np.isfinite(trace[n][mask]).any()))
    ]
    full = {name: trace[name][mask] for name in names if name in FIELDS}
    if "q_diff" in names:
        q = trace["q"][mask]
        full["q_diff"] = np.full(rows, np.nan)
        if reference is not None:
            q_ref = reference["q"][reference.tracking()]
            common = min(rows, len(q_ref))
            full["q_diff"][:common] = np.linalg.norm(q[:common] - q_ref[:common], axis=1)
    step = stride(rows)
    data = {name: _cast(full[name][::step], STORED[name]) for name in names}
    meta = {k: trace.meta[k] for k in META_KEYS if k in trace.meta}
    return Trace(data, len(data["t"]), trace.tracking_start, trace.status, meta)


def byte_planes(array: np.ndarray) -> np.ndarray:
    """``array`` as uint8 byte planes, shape (itemsize, size): column by column, then byte k of every value.

    Neighbouring samples of a smooth signal share their high bytes, so the planes deflate about a
    third smaller than the values themselves; :func:`from_byte_planes` inverts it exactly.
    """
    columns = np.asarray(array).reshape(len(array), -1).T  # one joint's samples contiguous
    values = np.ascontiguousarray(columns).reshape(-1)
    return np.ascontiguousarray(values.view(np.uint8).reshape(-1, values.itemsize).T)


def from_byte_planes(planes: np.ndarray, dtype: np.dtype[Any], shape: tuple[int, ...]) -> np.ndarray:
    """The array :func:`byte_planes` made ``planes`` from."""
    values = np.ascontiguousarray(planes.T).reshape(-1).view(dtype)
    rows = shape[0] if shape else 1
    return np.ascontiguousarray(values.reshape(-1, rows).T).reshape(shape)


def _npz_bytes(trace: Trace) -> bytes:
    arrays = {name: np.asarray(trace.data[name]) for name in STORED if name in trace.data}
    header = {
        "tracking_start": trace.tracking_start,
        "status": trace.status,
        "meta": trace.meta,
        "arrays": {name: [a.dtype.str, list(a.shape)] for name, a in arrays.items()},
    }
    entries = [(name, byte_planes(a)) for name, a in arrays.items()]
    entries.append(("__header__", np.array(json.dumps(header, sort_keys=True))))
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, array in entries:
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            payload = io.BytesIO()
            np.lib.format.write_array(payload, array, allow_pickle=False)
            archive.writestr(info, payload.getvalue(), compresslevel=9)
    return buffer.getvalue()


def _load_npz(path: Path) -> Trace:
    try:
        with np.load(path, allow_pickle=False) as npz:
            header = json.loads(str(npz["__header__"]))
            data = {
                name: from_byte_planes(npz[name], np.dtype(kind), tuple(shape))
                for name, (kind, shape) in header["arrays"].items()
            }
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ResultsError(f"plot data {str(path)!r} cannot be read: {exc}") from exc
    return Trace(data, len(data["t"]), header["tracking_start"], header["status"], header["meta"])


@dataclass
class PlotData:
    """The plot data of a results folder: a summary per run and decimated traces of the drawn runs."""

    summaries: dict[str, RunSummary]
    traces: dict[str, Trace]


def refresh(
    root: Path,
    rows: Iterable[Mapping[str, str]],
    drawn: Mapping[str, str | None],
    fields: Iterable[str] = tuple(STORED),
) -> None:
    """Rewrite ``root/plotdata`` from the traces, when every row with a trace file has it on disk.

    Args:
        root: The results folder.
        rows: The rows of ``results.csv``.
        drawn: The runs whose figures are drawn (their decimated traces are stored), each with the
            name of its reference run for ``q_diff`` (or ``None``).
        fields: The fields stored for them (:func:`stored_fields` of the figure kinds drawn).

    A folder without its traces (a clone) keeps its plot data untouched. Each trace file is read
    once: a reference trace stays in memory from its first use to its last.
    """
    with_trace = [r for r in rows if r.get("trace")]
    if not with_trace or not all((root / r["trace"]).is_file() for r in with_trace):
        return
    folder = root / FOLDER
    summaries: dict[str, Any] = {}
    keep = {folder / _SUMMARY}
    traces = {r["run"]: root / r["trace"] for r in with_trace}
    fields = tuple(fields)
    # how often each trace is read: for its own row, and as the reference of drawn runs
    reads = Counter(r["run"] for r in with_trace)
    reads.update(ref for r in with_trace if (ref := drawn.get(r["run"])) in traces and "q_diff" in fields)
    kept: dict[str, Trace] = {}  # traces read and still to be read again

    def load(name: str) -> Trace:
        trace = kept.pop(name) if name in kept else load_trace(traces[name])
        reads[name] -= 1
        if reads[name]:
            kept[name] = trace
        return trace

    for row in with_trace:
        trace = load(row["run"])
        summaries[row["run"]] = {"trace": row["trace"], **RunSummary.of(trace).to_json()}
        if row["run"] in drawn:
            ref_name = drawn[row["run"]]
            reference = load(ref_name) if ref_name in traces and "q_diff" in fields else None
            path = folder / f"{Path(row['trace']).stem}.npz"
            atomic_write(path, _npz_bytes(decimate(trace, reference, fields)))
            keep.add(path)
    # the drive records are the same for every run of an arm: each distinct list stored once
    drives: list[Any] = []
    for summary in summaries.values():
        if summary["drive"] not in drives:
            drives.append(summary["drive"])
        summary["drive"] = drives.index(summary["drive"])
    document = {"drives": drives, "runs": summaries}
    text = json.dumps(document, sort_keys=True, ensure_ascii=False, separators=(",", ":")) + "\n"
    atomic_write(folder / _SUMMARY, text.encode("utf-8"))
    for old in sorted(folder.glob("*.npz")):
        if old not in keep:
            old.unlink()


def write_settings(root: Path, settings: Mapping[str, Any]) -> None:
    """Store the comparison's ``report:`` settings in ``root/plotdata/report.json``."""
    text = json.dumps(dict(settings), indent=1, sort_keys=True) + "\n"
    atomic_write(root / FOLDER / "report.json", text.encode("utf-8"))


def read_settings(root: Path) -> dict[str, Any] | None:
    """The ``report:`` settings stored by :func:`write_settings` (``None`` when there are none).

    Raises:
        ResultsError: The file exists but is not a JSON object.
    """
    path = root / FOLDER / "report.json"
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ResultsError(f"{path}: cannot be read: {exc}") from exc
    if not isinstance(data, dict):
        raise ResultsError(f"{path}: must hold a JSON object, got {type(data).__name__}")
    return data


def load(root: Path, rows: Iterable[Mapping[str, str]]) -> PlotData:
    """The plot data of ``root`` (empty when there is none).

    Raises:
        ResultsError: A plot-data file exists but cannot be read.
    """
    folder = root / FOLDER
    path = folder / _SUMMARY
    if not path.is_file():
        return PlotData({}, {})
    try:
        stored = json.loads(path.read_text(encoding="utf-8"))
        drives = stored["drives"]
        summaries = {
            name: RunSummary.from_json({**data, "drive": drives[data["drive"]]})
            for name, data in stored["runs"].items()
        }
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ResultsError(f"plot data {str(path)!r} cannot be read: {exc}") from exc
    traces = {}
    for row in rows:
        if row.get("trace"):
            npz = folder / f"{Path(row['trace']).stem}.npz"
            if npz.is_file():
                traces[row["run"]] = _load_npz(npz)
    return PlotData(summaries, traces)


__all__ = [
    "FIELDS",
    "FOLDER",
    "KIND_FIELDS",
    "MAX_POINTS",
    "OPTIONAL",
    "STORED",
    "PlotData",
    "RunSummary",
    "decimate",
    "load",
    "read_settings",
    "refresh",
    "stored_fields",
    "stride",
    "write_settings",
]
