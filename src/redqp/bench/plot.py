"""The performance report's plot: the step times of the planar chains against their length n."""

from __future__ import annotations

import math

from matplotlib.figure import Figure

from redqp.bench.cases import planar_links
from redqp.bench.rows import Rows
from redqp.bench.tables import Document, models
from redqp.report.canvas import new_figure, style
from redqp.resolvers.methods import CLOSED_FORM, QP_METHODS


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


def batch_scaling_figure(doc: Document) -> Figure:
    """µs per simulation-step of the batched engine against the batch size, per model; bare ``mj_step`` dashed."""
    points = doc.get("batch_scaling", [])
    rows = Rows(doc["results"])
    names = [m for m in models(doc) if any(p["model"] == m for p in points)]
    with style():
        cols = min(3, max(1, len(names)))
        rows_of_panels = max(1, math.ceil(len(names) / cols))
        fig = new_figure(4.2 * cols, 3.4 * rows_of_panels)
        axes = fig.subplots(rows_of_panels, cols, squeeze=False).ravel()
        for ax in axes[len(names) :]:
            ax.set_visible(False)
        for ax, model in zip(axes, names, strict=False):
            for method, marker in (("pseudoinverse", "o"), ("qp", "s")):
                mine = sorted((p["batch"], p["us"], p["us"] / p["over_mj_step"]) for p in points
                              if p["model"] == model and p["method"] == method)  # fmt: skip
                if not mine:
                    continue
                sizes, times, bare = zip(*mine, strict=True)
                ax.plot(sizes, times, "-", marker=marker, ms=4, lw=1.2, label=f"{method} (batched)")
                ax.plot(sizes, bare, "k--", lw=0.8, label="bare mj_step" if method == "pseudoinverse" else None)
            serial = rows.median(model, "runner_step", "pseudoinverse")
            if math.isfinite(serial):
                ax.axhline(serial, color="0.4", ls=":", lw=1.0, label="per-run engine, pseudoinverse")
            ax.set_xscale("log", base=2)
            ax.set_yscale("log")
            ax.set_xlabel("simulations in the batch B")
            ax.set_ylabel("median µs per simulation-step")
            ax.set_title(model)
            ax.legend(loc="upper right", frameon=False, fontsize="small")
    return fig
