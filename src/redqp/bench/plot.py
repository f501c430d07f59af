"""The performance report's plot: the step times of the planar chains against their length n."""

from __future__ import annotations

import math

from matplotlib.figure import Figure

from redqp.bench.cases import planar_links
from redqp.bench.rows import Rows
from redqp.bench.tables import Document, models
from redqp.registry import CLOSED_FORM, QP_METHODS
from redqp.report.canvas import new_figure, style


def step_time_figure(doc: Document) -> Figure:
    """Median time [µs] against n for the planar chains: outer loops (left), full steps (right)."""
    rows = Rows(doc["results"])
    chains = sorted((planar_links(m) or 0, m) for m in models(doc) if planar_links(m))
    with style():
        fig = new_figure(10.0, 4.0)
        left, right = fig.subplots(1, 2)
        ns = [n for n, _ in chains]
        outer_labels = [*CLOSED_FORM, *(f"{m}/daqp" for m in QP_METHODS), "qp/osqp", "qp/proxqp"]
        series = [("outer", lab, lab) for lab in outer_labels]
        series += [
            ("mink_solve_ik", "mink/daqp", "mink.solve_ik (daqp)"),
            ("mink_problem", "qp/daqp", "qp/daqp, mink's problem"),
        ]
        for kind, lab, name in series:
            ys = [rows.median(m, kind, lab) for _, m in chains]
            if any(math.isfinite(y) for y in ys):
                dash = "--" if kind.startswith("mink") else "-"
                left.plot(ns, ys, dash, marker="o", ms=3, lw=1.2, label=name)
        left.set_title("outer-loop step (joint-limit box for the QPs)")
        for lab in sorted(rows.labels("full_step")):
            right.plot(ns, [rows.median(m, "full_step", lab) for _, m in chains], marker="o", ms=3, lw=1.2, label=lab)
        mj = [rows.median(m, "mj_step", "mj_step") for _, m in chains]
        right.plot(ns, mj, "k--", marker="s", ms=3, lw=1.2, label="bare mj_step")
        right.plot(ns, [10 * t for t in mj], "k:", lw=1.0, label="10 × mj_step (target)")
        right.set_title("full two-loop control step")
        for ax in (left, right):
            ax.set_xlabel("planar chain links n")
            ax.set_ylabel("median time [µs]")
            ax.set_yscale("log")
            ax.set_xticks(ns)
            ax.legend(loc="upper left", ncols=2, frameon=False)
    return fig
