"""The benchmark's tidy result rows, and the ratios and performance targets derived from them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from redqp.bench.timing import Stats

#: One measured quantity: model, n, kind, method, backend, the statistics [µs] and extras (stage, ...).
Row = dict[str, Any]


@dataclass
class Rows:
    """The tidy result rows, one per measured quantity."""

    rows: list[Row] = field(default_factory=list)

    def add(self, model: str, n: int, kind: str, label: str, stats: Stats, **extra: Any) -> None:
        method, _, backend = label.partition("/")
        self.rows.append(
            {
                "model": model,
                "n": n,
                "kind": kind,
                "method": method,
                "backend": backend or None,
                **stats.as_dict(),
                **extra,
            }
        )

    def get(self, model: str, kind: str, label: str, stage: str | None = None) -> Row | None:
        """The row of ``model``'s ``kind`` measured for ``label`` (``method`` or ``method/backend``).

        ``stage`` names the stage of a ``stage`` or ``qp_stage`` row; ``None`` for the other kinds.
        """
        for row in self.rows:
            if row["model"] == model and row["kind"] == kind and label_of(row) == label and row.get("stage") == stage:
                return row
        return None

    def median(self, model: str, kind: str, label: str, stage: str | None = None) -> float:
        """The median [µs] of :meth:`get`'s row, NaN when there is none."""
        row = self.get(model, kind, label, stage)
        return float("nan") if row is None else float(row["median_us"])

    def labels(self, kind: str, model: str | None = None) -> list[str]:
        """The labels measured for ``kind`` (of ``model``, or of any model), in the order first measured."""
        out: list[str] = []
        for row in self.rows:
            if row["kind"] == kind and (model is None or row["model"] == model) and label_of(row) not in out:
                out.append(label_of(row))
        return out

    def fastest_qp(self, model: str, kind: str) -> str:
        """The label of the QP backend with the smallest median for ``model``'s ``kind`` ("" when none)."""
        best, best_t = "", float("inf")
        for row in self.rows:
            qp_row = row["model"] == model and row["kind"] == kind and row["method"] == "qp" and row["backend"]
            if qp_row and row["median_us"] < best_t:
                best, best_t = label_of(row), row["median_us"]
        return best


def label_of(row: Row) -> str:
    """A row's label: its ``method``, with ``/backend`` when it has one (``qp/daqp``)."""
    return row["method"] + (f"/{row['backend']}" if row.get("backend") else "")


# -- ratios and targets -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Target:
    """One performance target: ``ratio`` must be ``≤ bound`` (or ``≥`` when ``at_least``)."""

    name: str
    description: str
    bound: float
    at_least: bool = False

    def met(self, value: float) -> bool:
        return bool(value >= self.bound) if self.at_least else bool(value <= self.bound)


TARGETS = (
    Target("full_step_over_mj_step_3dof", "full step (qp, joint limits, fastest backend) / mj_step, paper arm", 10.0),
    Target("qp_over_pinv_outer", "qp outer loop (joint limits, fastest backend) / pseudoinverse outer loop", 1.2),
    Target("mink_over_redqp_outer", "mink.solve_ik / redqp qp outer loop, mink's problem, same backend", 3.0, True),
    Target("osqp_over_daqp_outer", "qp outer loop, osqp (persistent) / daqp", 3.0),
    Target("proxsuite_over_daqp_outer", "qp outer loop, proxqp (persistent) / daqp", 3.0),
    Target("full_step_over_mj_step_n30", "full step (qp, joint limits, fastest backend) / mj_step, planar_30", 10.0),
    Target("realtime_factor_paper", "paper comparison: simulated s per wall s per core", 30.0, True),
    Target("batched_pinv_step_over_mj_step", "batched pseudoinverse step per simulation / mj_step, paper arm", 3.0),
    Target("batched_qp_step_over_mj_step", "batched qp step (position limit) per simulation / mj_step, paper arm", 6.0),
    Target(
        "batched_qp_binding_step_over_mj_step",
        "batched qp step per simulation / mj_step, paper arm, position limit binding (q3 ≤ 130°, α = 0)",
        4.0,
    ),
    Target(
        "batched_collision_step_over_mj_step",
        "batched qp step per simulation / mj_step, paper arm, collision limit beside a post (audited plants)",
        10.0,
    ),
    Target("batched_over_serial_pinv", "per-run engine step / batched step per simulation, pseudoinverse", 8.0, True),
)


def ratios(rows: Rows, realtime: dict[str, Any]) -> tuple[dict[str, float], dict[str, str]]:
    """The ratios of :data:`TARGETS` (and a few more), and what each compares."""
    out: dict[str, float] = {}
    what: dict[str, str] = {}
    for model, key in (("paper_arm", "full_step_over_mj_step_3dof"), ("planar_30", "full_step_over_mj_step_n30")):
        label = rows.fastest_qp(model, "full_step")
        out[key] = rows.median(model, "full_step", label) / rows.median(model, "mj_step", "mj_step")
        what[key] = f"{model}: full_step[{label}] / mj_step"
    fastest = rows.fastest_qp("paper_arm", "outer")
    out["qp_over_pinv_outer"] = rows.median("paper_arm", "outer", fastest) / rows.median(
        "paper_arm", "outer", "pseudoinverse"
    )
    what["qp_over_pinv_outer"] = f"paper_arm: outer[{fastest}] / outer[pseudoinverse]"
    out["mink_over_redqp_outer"] = rows.median("paper_arm", "mink_solve_ik", "mink/daqp") / rows.median(
        "paper_arm", "mink_problem", "qp/daqp"
    )
    what["mink_over_redqp_outer"] = "paper_arm: mink_solve_ik[daqp] / mink_problem[qp/daqp]"
    out["mink_outer_over_redqp_outer"] = rows.median("paper_arm", "mink_outer", "mink/daqp") / rows.median(
        "paper_arm", "mink_problem", "qp/daqp"
    )
    what["mink_outer_over_redqp_outer"] = (
        "paper_arm: mink_outer[daqp] (whole MinkResolver step) / mink_problem[qp/daqp]"
    )
    for backend, key in (("osqp", "osqp_over_daqp_outer"), ("proxqp", "proxsuite_over_daqp_outer")):
        out[key] = rows.median("paper_arm", "outer", f"qp/{backend}") / rows.median("paper_arm", "outer", "qp/daqp")
        what[key] = f"paper_arm: outer[qp/{backend}] / outer[qp/daqp]"
    out["realtime_factor_paper"] = float(realtime["factor"])
    what["realtime_factor_paper"] = (
        f"{realtime['simulated_s']:.1f} simulated s / {realtime['wall_s']:.1f} wall s, "
        f"{realtime['runs']} runs, one process" + (" (subset)" if realtime["subset"] else "")
    )
    return out, what
