"""What stands in the way of each performance target not met, from the measured stages and peers.

:func:`obstacles` explains every target of :data:`redqp.bench.rows.TARGETS` that the benchmark
document marks as not met with the numbers it measured (the stages of one step, the outer loops,
the peers and the real-time runs): one Markdown bullet per target, nothing for a target met.
"""

from __future__ import annotations

from redqp.bench.rows import Rows, label_of
from redqp.bench.tables import Document, per_method


def _full_step(rows: Rows, key: str, ratio: float, model: str, qp_parts: str) -> str:
    label = rows.fastest_qp(model, "full_step")
    mj = rows.median(model, "mj_step", "mj_step")
    full = rows.median(model, "full_step", label)
    st_label = label if rows.get(model, "stage", label, "outer") else "qp/daqp"
    stages = [r for r in rows.rows if r["model"] == model and r["kind"] == "stage" and label_of(r) == st_label]
    parts = ", ".join(f"{r['stage']} {r['median_us']:.1f}" for r in stages)
    return (
        f"- **`{key}` = {ratio:.1f}** ({model}, {label}): the full step takes {full:.1f} µs, the bare "
        f"`mj_step` {mj:.1f} µs, so 10 × `mj_step` leaves {9 * mj:.1f} µs for everything that is not "
        f"`mj_step`. Measured inside the step [µs]: {parts}. Every stage but `mj_step` is Python driving "
        "numpy, MuJoCo and the QP backend through a handful of calls of 0.3–1 µs each; the outer loop "
        f"alone is over that budget (its stages [µs]: {qp_parts}). What is left is interpreter "
        "overhead, not arithmetic: docs/peers.md's lean numpy step (no validation, no limits object, no "
        "trace) is ~18 µs on the paper arm, a compiled step 4–8 µs; 10 × `mj_step` needs the latter."
    )


def _qp_over_pinv(rows: Rows, ratio: float, qp_stages: dict[str, float], qp_parts: str) -> str:
    fast = rows.fastest_qp("paper_arm", "outer")
    pinv = rows.median("paper_arm", "outer", "pseudoinverse")
    qp = rows.median("paper_arm", "outer", fast)
    solve_us = qp_stages.get("solve", float("nan"))
    return (
        f"- **`qp_over_pinv_outer` = {ratio:.2f}**: the pseudoinverse outer loop is "
        f"{pinv:.1f} µs (the command, the gradient, one 2 × 2 LU solve, four products); the {fast} outer "
        f"loop is {qp:.1f} µs, of which the backend call is {solve_us:.1f} µs. 1.2 × would leave "
        f"{0.2 * pinv:.1f} µs beyond the pseudoinverse's own work for the limits, the assembly, the "
        f"validation of the problem, the backend and the check of the answer together (measured [µs]: "
        f"{qp_parts}): "
        + ("the backend call alone exceeds it." if solve_us > 0.2 * pinv else "less than those stages need together.")
        + " The ratio is bounded below by (pseudoinverse work + solver call) / pseudoinverse work as "
        "long as both are Python."
    )


def _mink(rows: Rows, ratio: float) -> str:
    mk = rows.median("paper_arm", "mink_solve_ik", "mink/daqp")
    ours = rows.median("paper_arm", "mink_problem", "qp/daqp")
    return (
        f"- **`mink_over_redqp_outer` = {ratio:.2f}**: `mink.solve_ik` takes "
        f"{mk:.1f} µs, redqp's whole QP outer step on the same problem {ours:.1f} µs; 3 × needs "
        f"{mk / 3:.1f} µs. The remaining gap is the stage costs of the QP outer step above (the validation "
        "and feasibility check that mink does not do, and the limit evaluation)."
    )


def _realtime(doc: Document, ratio: float) -> str:
    rt = doc["realtime"]
    parts = ", ".join(
        f"{method} {wall:.1f} s for {sim:.0f} simulated s ({sim / wall:.0f} ×)"
        for method, (sim, wall, _) in per_method(rt).items()
    )
    return (
        f"- **`realtime_factor_paper` = {ratio:.1f}**: {rt['simulated_s']:.0f} "
        f"simulated s took {rt['wall_s']:.1f} s of one core ({parts}). 30 × means at most "
        f"{1e6 / 30 / 1000:.0f} µs per 1 ms control step *including* the runner's checks, cost evaluation and "
        "trace recording (the `runner step` rows above); the mink runs alone, a quarter of the comparison, "
        "cost more than that per step in `mink.solve_ik` itself."
    )


def obstacles(doc: Document) -> list[str]:
    """One Markdown bullet per target not met: what the measured numbers leave for it."""
    rows = Rows(doc["results"])
    ratios = doc["ratios"]
    met = {t["name"]: t["met"] for t in doc["targets"]}
    out: list[str] = []
    qp_stages = {r["stage"]: r["median_us"] for r in rows.rows if r["model"] == "paper_arm" and r["kind"] == "qp_stage"}
    qp_parts = ", ".join(f"{name} {value:.1f}" for name, value in qp_stages.items())
    for key, model in (("full_step_over_mj_step_3dof", "paper_arm"), ("full_step_over_mj_step_n30", "planar_30")):
        if not met.get(key, True):
            out.append(_full_step(rows, key, ratios[key], model, qp_parts))
    if not met.get("qp_over_pinv_outer", True):
        out.append(_qp_over_pinv(rows, ratios["qp_over_pinv_outer"], qp_stages, qp_parts))
    if not met.get("mink_over_redqp_outer", True):
        out.append(_mink(rows, ratios["mink_over_redqp_outer"]))
    for key, backend in (("osqp_over_daqp_outer", "osqp"), ("proxsuite_over_daqp_outer", "proxqp")):
        if not met.get(key, True):
            out.append(
                f"- **`{key}` = {ratios[key]:.2f}**: the {backend} backend's own iterations dominate "
                f"({rows.median('paper_arm', 'outer', f'qp/{backend}'):.1f} µs against "
                f"{rows.median('paper_arm', 'outer', 'qp/daqp'):.1f} µs for daqp)."
            )
    if not met.get("realtime_factor_paper", True):
        out.append(_realtime(doc, ratios["realtime_factor_paper"]))
    return out
