r"""The columns of ``results.csv``, each declared once: name, type, unit, meaning, NaN, history.

:data:`RESULT_COLUMNS` is the one declaration. The metric columns are the fields of
:class:`RunMetrics`, each annotated with its :class:`ColumnDoc`; the columns around them (what
the run is, how it ended, how it was run) are declared here beside them. Everything else reads
this table:

- :data:`COLUMNS`, the order :class:`~redqp.results.store.ResultsStore` writes;
- :func:`columns_of_kind` and :data:`OPTIONAL`, the types and the columns older files lack, which
  :mod:`redqp.results.table` reads and :func:`redqp.report.data.load_results` accepts missing;
- :func:`markdown_table`, the README's table of the columns (a test holds the README to it).

A column added after the first results files were written names that addition in ``since``:
files written before it lack the column, and readers take it as NaN (or empty) there.

Every metric is taken over the tracking phase; the error metrics skip its first ``transient``
seconds (see :mod:`redqp.results.metrics` for the formulas). A run that never tracked (status
``error``) has NaN in every float metric.
"""

from __future__ import annotations

import math
import typing
from dataclasses import asdict, dataclass, fields
from typing import Annotated, Any, Literal

from redqp.registry import COLLISION_INFLUENCE

#: How a column is read: text, a float (an empty cell is NaN), an integer, the primary status
#: (:class:`~redqp.status.RunStatus`), or the set of statuses (:func:`redqp.status.parse_flags`).
Kind = Literal["text", "float", "int", "status", "flags"]


@dataclass(frozen=True)
class ColumnDoc:
    """What a column holds, for people: the README row of a column but its name and type.

    Attributes:
        description: What the value is, in a line.
        unit: Its unit (``""``: none, or the secondary cost's own).
        nan: When the cell is NaN (floats) or empty (text), besides a run that never tracked.
        since: The addition that introduced the column (``""``: every results.csv has it);
            files written before it lack the column.
    """

    description: str
    unit: str = ""
    nan: str = ""
    since: str = ""


@dataclass(frozen=True)
class Column:
    """One column of ``results.csv``.

    Attributes:
        name: Its header.
        kind: How it is read (:data:`Kind`).
        doc: What it holds.
    """

    name: str
    kind: Kind
    doc: ColumnDoc

    @property
    def optional(self) -> bool:
        """Whether results files written before the column's addition lack it."""
        return bool(self.doc.since)


_AUDIT = "the collision audit"
_LYAPUNOV = "the Lyapunov estimate"
_POSE = "pose-task errors in their own units"
_BATCHED = "the batched engine"
_STATUSES = "the run statuses"
_NO_POSE = "tasks without orientation"


@dataclass(frozen=True)
class RunMetrics:
    r"""The scalar results of one run: each field is the metric column of ``results.csv`` it names.

    Position errors are of the position rows ``x̃`` of the task [m]; a pose task's orientation
    rows (the world rotation vector ``ω`` [rad]) get their own three columns. ``V`` is the
    reconstructed Lyapunov function of :mod:`redqp.results.metrics`,
    ``V = ½‖x̃‖² + ½ γ ‖v_d − q̇‖²`` with ``γ = 2 γ_min``.
    """

    rms_error: Annotated[
        float, ColumnDoc("RMS position error norm after the transient (of the position rows of a pose task)", "m")
    ]
    max_error: Annotated[float, ColumnDoc("largest position error norm after the transient", "m")]
    final_error: Annotated[float, ColumnDoc("position error norm at the last tracking step", "m")]
    cost_initial: Annotated[float, ColumnDoc("secondary cost H(q) at the start of tracking", "the cost's", "no cost")]
    cost_final: Annotated[float, ColumnDoc("secondary cost H(q) at the last tracking step", "the cost's", "no cost")]
    max_limit_violation: Annotated[
        float,
        ColumnDoc(
            "largest distance of a joint beyond its range on the plant during tracking; 0 when inside",
            "rad",
            "no joint has a range",
        ),
    ]
    saturation_fraction: Annotated[float, ColumnDoc("fraction of tracking steps with a motor at its torque limit")]
    solver_failures: Annotated[int, ColumnDoc("tracking steps where the outer loop failed and used its fallback")]
    solve_time_median_us: Annotated[
        float,
        ColumnDoc("median outer-loop compute time per step (batched: the batch's step time shared equally)", "µs"),
    ]
    solve_time_p99_us: Annotated[
        float, ColumnDoc("99th percentile of the outer-loop compute time per step (batched: likewise shared)", "µs")
    ]
    tracked_s: Annotated[float, ColumnDoc("tracking time simulated (less than the duration if the run diverged)", "s")]
    lyapunov_initial: Annotated[
        float,
        ColumnDoc(
            "Lyapunov function V = ½‖x̃‖² + ½γ‖v_d − q̇‖² at the start of tracking (γ = 2 γ_min; the whole x̃)",
            since=_LYAPUNOV,
        ),
    ] = math.nan
    lyapunov_final: Annotated[float, ColumnDoc("V at the last tracking step", since=_LYAPUNOV)] = math.nan
    lyapunov_rising_fraction: Annotated[
        float,
        ColumnDoc("fraction of steady steps (after the transient) where V increased", since=_LYAPUNOV),
    ] = math.nan
    max_jacobian_norm: Annotated[
        float,
        ColumnDoc("k_J: largest spectral norm ‖J(q)‖₂ of the task Jacobian during tracking", "m/rad", since=_LYAPUNOV),
    ] = math.nan
    gain_condition_gamma_min: Annotated[
        float,
        ColumnDoc("γ_min = k_J² / (4 λmin(K) λmin(Kv)), the bound of the stability condition (13)", since=_LYAPUNOV),
    ] = math.nan
    rms_orientation_error: Annotated[
        float, ColumnDoc("RMS orientation error norm ‖ω‖ after the transient", "rad", _NO_POSE, _POSE)
    ] = math.nan
    max_orientation_error: Annotated[
        float, ColumnDoc("largest orientation error norm ‖ω‖ after the transient", "rad", _NO_POSE, _POSE)
    ] = math.nan
    final_orientation_error: Annotated[
        float, ColumnDoc("orientation error norm ‖ω‖ at the last tracking step", "rad", _NO_POSE, _POSE)
    ] = math.nan
    min_distance: Annotated[
        float,
        ColumnDoc(
            "smallest signed distance of the audited geom pairs on the plant over the run, at every integration "
            "step (negative: penetration)",
            "m",
            "nothing is audited",
            _AUDIT,
        ),
    ] = math.nan
    contact_time: Annotated[
        float, ColumnDoc("simulated time with a contact of the robot on the plant", "s", "not audited", _AUDIT)
    ] = math.nan
    influence_time: Annotated[
        float,
        ColumnDoc(
            "simulated time with a robot–obstacle pair closer than the influence distance d_i on the plant (d_i: "
            "the run's collision limits' largest, else an obstacle_distance cost's, else "
            f"{COLLISION_INFLUENCE:g} m)",
            "s",
            "no robot–obstacle pair is audited",
            "the influence time",
        ),
    ] = math.nan

    @classmethod
    def empty(cls) -> RunMetrics:
        """The metrics of a run with no tracking step: NaN, no failure, nothing tracked."""
        values: dict[str, Any] = {f.name: math.nan for f in fields(cls)}
        return cls(**{**values, "solver_failures": 0, "tracked_s": 0.0})

    def as_dict(self) -> dict[str, float | int]:
        """The metrics by column name."""
        return asdict(self)


def _metric_columns() -> tuple[Column, ...]:
    """The columns of :class:`RunMetrics`' fields, in field order, typed by their annotation."""
    hints = typing.get_type_hints(RunMetrics, include_extras=True)
    out = []
    for f in fields(RunMetrics):
        value_type, doc = typing.get_args(hints[f.name])
        out.append(Column(f.name, "int" if value_type is int else "float", doc))
    return tuple(out)


#: Every fixed column of ``results.csv``, in the order written (swept keys follow them).
RESULT_COLUMNS: tuple[Column, ...] = (
    Column("run", "text", ColumnDoc("unique run name, `<experiment>/<method>/<key>=<value>...`")),
    Column("experiment", "text", ColumnDoc("experiment the run belongs to")),
    Column("method", "text", ColumnDoc("outer-loop method (`outer.method`)")),
    Column("solver", "text", ColumnDoc("qpsolvers backend (`outer.solver`)", nan="methods without a QP")),
    Column("alpha", "float", ColumnDoc("gradient-projection gain α (`outer.alpha`)")),
    Column("cost", "text", ColumnDoc("secondary cost (`outer.cost`)", nan="no cost")),
    Column("status", "status", ColumnDoc("primary status: the most severe of `flags` (see `redqp.status.RunStatus`)")),
    Column(
        "flags",
        "flags",
        ColumnDoc("every status that applies, most severe first, joined by `;` (`ok` when none)", since=_STATUSES),
    ),
    Column(
        "detail",
        "text",
        ColumnDoc(
            "why the run is not `ok`, in words (the error message, the divergence, the exceeded tolerance)",
            nan="`ok` runs",
            since=_STATUSES,
        ),
    ),
    *_metric_columns(),
    Column("transient_s", "float", ColumnDoc("tracking time skipped by the error metrics (`transient`)", "s")),
    Column(
        "wall_s",
        "float",
        ColumnDoc("wall-clock time of the run: build, simulate, save (batched: its share of its batch's)", "s"),
    ),
    Column(
        "engine",
        "text",
        ColumnDoc(
            "`batched` (stepped in lockstep with the other runs of its batch) or `serial` (its own loop)",
            nan="runs that raised",
            since=_BATCHED,
        ),
    ),
    Column("config_hash", "text", ColumnDoc("first 16 hex digits of the SHA-256 of the run's config (resume key)")),
    Column("trace", "text", ColumnDoc("trace file, relative to the results folder", nan="runs that raised")),
)
#: The fixed columns' names, in the order written.
COLUMNS: tuple[str, ...] = tuple(c.name for c in RESULT_COLUMNS)
#: The columns results files written before their addition lack (read as NaN or empty when absent).
OPTIONAL: frozenset[str] = frozenset(c.name for c in RESULT_COLUMNS if c.optional)


def columns_of_kind(kind: Kind) -> tuple[str, ...]:
    """The names of the columns read as ``kind``, in column order."""
    return tuple(c.name for c in RESULT_COLUMNS if c.kind == kind)


#: The header of the README's table of the columns (:func:`markdown_table`).
TABLE_HEADER = "| column | type | unit | meaning | NaN or empty when | since |"


def markdown_table() -> str:
    """The README's table of the columns of ``results.csv``: one row per column, in order."""
    rows = [TABLE_HEADER, "|---|---|---|---|---|---|"]
    for c in RESULT_COLUMNS:
        d = c.doc
        rows.append(f"| `{c.name}` | {c.kind} | {d.unit} | {d.description} | {d.nan} | {d.since} |")
    return "\n".join(rows)


__all__ = [
    "COLUMNS",
    "OPTIONAL",
    "RESULT_COLUMNS",
    "TABLE_HEADER",
    "Column",
    "ColumnDoc",
    "Kind",
    "RunMetrics",
    "columns_of_kind",
    "markdown_table",
]
