"""The performance report: ``README.md`` and ``step_time.png`` from the benchmark document alone.

:func:`write_report` is a pure function of the JSON written by ``redqp bench --json`` (and, when
the folder holds one, of ``baseline.json``, the same benchmark run on the code before the fast
path, for a before/after table). Run ``make bench`` to regenerate both.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from redqp.bench.cases import MODELS, planar_links
from redqp.registry import CLOSED_FORM, QP_METHODS
from redqp.report.blocks import Table
from redqp.report.document import table_lines
from redqp.report.figures import new_figure, png_bytes, style

#: The command that regenerates the report (the Makefile's ``bench`` target).
COMMAND = "redqp bench --json comparisons/performance/bench.json --report comparisons/performance"
PLOT = "step_time.png"
BASELINE = "baseline.json"

Row = dict[str, Any]


def _label(row: Row) -> str:
    return row["method"] + (f"/{row['backend']}" if row.get("backend") else "")


def _find(rows: Iterable[Row], model: str, kind: str, label: str, stage: str | None = None) -> Row | None:
    for row in rows:
        if row["model"] == model and row["kind"] == kind and _label(row) == label and row.get("stage") == stage:
            return row
    return None


def _us(value: float | None, digits: int = 1) -> str:
    if value is None or not math.isfinite(value):
        return "–"
    return f"{value:.{digits}f}"


def _cell(row: Row | None) -> str:
    return "–" if row is None else f"{_us(row['median_us'])} ({_us(row['p99_us'])})"


def _table(header: Sequence[str], body: Iterable[Sequence[str]], align: str | None = None) -> list[str]:
    """Markdown lines of a table, numbers right-aligned (``align``: one ``l``/``r`` per column)."""
    table = Table(tuple(header), tuple(tuple(cells) for cells in body), align=align or "l" + "r" * (len(header) - 1))
    return table_lines(table)


def _models(doc: dict[str, Any]) -> list[str]:
    present = {row["model"] for row in doc["results"]}
    return [m for m in MODELS if m in present]


def _fastest(rows: list[Row], model: str, kind: str) -> str:
    best = min(
        (r for r in rows if r["model"] == model and r["kind"] == kind and r["method"] == "qp" and r.get("backend")),
        key=lambda r: r["median_us"],
        default=None,
    )
    return "" if best is None else _label(best)


# -- sections ---------------------------------------------------------------------------------------


def _metadata(doc: dict[str, Any]) -> list[str]:
    meta = doc["meta"]
    pkgs = meta.get("packages", {})
    backends = meta.get("backends", {})
    load = meta.get("load_average") or []
    load_end = meta.get("load_average_end") or []
    items = [
        ("date", meta.get("date", "")),
        ("git commit", meta.get("git_commit", "")),
        ("CPU", f"{meta.get('cpu', '')} ({meta.get('cpus', '?')} logical cores)"),
        ("platform", meta.get("platform", "")),
        ("Python", meta.get("python", "")),
        ("packages", ", ".join(f"{k} {v}" for k, v in pkgs.items())),
        ("QP backends", ", ".join(f"{k} {v}" for k, v in backends.items())),
        ("load average (1, 5, 15 min) at start / end", f"{_loads(load)} / {_loads(load_end)}"),
        (
            "samples",
            f"{meta.get('samples_per_quantity', '?')} per quantity ({meta.get('rounds', '?')} interleaved "
            f"rounds × blocks of {meta.get('block', '?')} consecutive calls)",
        ),
        (
            "benchmark wall time",
            f"{meta.get('bench_wall_s', float('nan')):.0f} s" + (" (--quick)" if meta.get("quick") else ""),
        ),
    ]
    return _table(["", ""], [(k, str(v)) for k, v in items], "ll")


def _loads(values: Sequence[float]) -> str:
    return ", ".join(f"{v:.2f}" for v in values) if values else "?"


def _targets(doc: dict[str, Any], baseline: dict[str, Any] | None) -> list[str]:
    header = ["target", "bound", "measured", "what is compared", "verdict"]
    if baseline is not None:
        header.insert(3, "before")
    body = []
    for t in doc["targets"]:
        sign = "≥" if t["at_least"] else "≤"
        cells = [
            f"`{t['name']}`: {t['description']}",
            f"{sign} {t['bound']:g}",
            f"**{t['value']:.2f}**",
            t["compares"],
            "met" if t["met"] else "**not met**",
        ]
        if baseline is not None:
            cells.insert(3, f"{baseline['ratios'].get(t['name'], float('nan')):.2f}")
        body.append(cells)
    return _table(header, body, "lrr" + ("r" if baseline is not None else "") + "ll")


def _breakdown(doc: dict[str, Any]) -> list[str]:
    rows = doc["results"]
    out: list[str] = []
    for model in _models(doc):
        labels = sorted({_label(r) for r in rows if r["model"] == model and r["kind"] == "stage"})
        if not labels:
            continue
        out += [f"**{model}** (medians [µs] of each stage, measured inside one step; share of their sum):", ""]
        stages = [r["stage"] for r in rows if r["model"] == model and r["kind"] == "stage" and _label(r) == labels[0]]
        header = ["stage", *labels]
        body = []
        sums = {lab: sum(_stage(rows, model, lab, st) for st in stages) for lab in labels}
        for st in stages:
            cells = [st]
            for lab in labels:
                v = _stage(rows, model, lab, st)
                cells.append(f"{v:.1f} ({100 * v / sums[lab]:.0f} %)")
            body.append(cells)
        body.append(["**sum of the stages**", *[f"**{sums[lab]:.1f}**" for lab in labels]])
        body.append(["full step, timed whole", *[_cell(_find(rows, model, "full_step", lab)) for lab in labels]])
        body.append(
            [
                "runner step: a whole run / its steps, a mean (+ checks, cost, trace recording)",
                *[_cell(_find(rows, model, "runner_step", lab)) for lab in labels],
            ]
        )
        body.append(["bare `mj_step`", *[_cell(_find(rows, model, "mj_step", "mj_step")) for _ in labels]])
        out += _table(header, body)
        out.append("")
        qp_stages = [r for r in rows if r["model"] == model and r["kind"] == "qp_stage"]
        if qp_stages:
            total = sum(r["median_us"] for r in qp_stages)
            out += [f"Inside the QP outer step ({_label(qp_stages[0])}, the `QPResolver.on_stage` hook):", ""]
            out += _table(
                ["stage", "median [µs]", "p99 [µs]", "share"],
                [
                    (r["stage"], _us(r["median_us"]), _us(r["p99_us"]), f"{100 * r['median_us'] / total:.0f} %")
                    for r in qp_stages
                ],
            )
            out.append("")
    return out


def _stage(rows: list[Row], model: str, label: str, stage: str) -> float:
    row = _find(rows, model, "stage", label, stage)
    return float("nan") if row is None else float(row["median_us"])


def _obstacles(doc: dict[str, Any]) -> list[str]:
    """What stands in the way of each target not met, from the measured stages and peers."""
    rows = doc["results"]
    ratios = doc["ratios"]
    met = {t["name"]: t["met"] for t in doc["targets"]}
    out: list[str] = []

    def stage(model: str, label: str, name: str) -> float:
        return _stage(rows, model, label, name)

    def median(model: str, kind: str, label: str) -> float:
        row = _find(rows, model, kind, label)
        return float("nan") if row is None else float(row["median_us"])

    qp_stages = {r["stage"]: r["median_us"] for r in rows if r["model"] == "paper_arm" and r["kind"] == "qp_stage"}
    qp_parts = ", ".join(f"{name} {value:.1f}" for name, value in qp_stages.items())
    for key, model in (("full_step_over_mj_step_3dof", "paper_arm"), ("full_step_over_mj_step_n30", "planar_30")):
        if met.get(key, True):
            continue
        label = _fastest(rows, model, "full_step")
        mj = median(model, "mj_step", "mj_step")
        full = median(model, "full_step", label)
        st_label = label if _find(rows, model, "stage", label, "outer") else "qp/daqp"
        stages = [r for r in rows if r["model"] == model and r["kind"] == "stage" and _label(r) == st_label]
        parts = ", ".join(f"{r['stage']} {r['median_us']:.1f}" for r in stages)
        out.append(
            f"- **`{key}` = {ratios[key]:.1f}** ({model}, {label}): the full step takes {full:.1f} µs, the bare "
            f"`mj_step` {mj:.1f} µs, so 10 × `mj_step` leaves {9 * mj:.1f} µs for everything that is not "
            f"`mj_step`. Measured inside the step [µs]: {parts}. Every stage but `mj_step` is Python driving "
            "numpy, MuJoCo and the QP backend through a handful of calls of 0.3–1 µs each; the outer loop "
            f"alone is over that budget (its stages [µs]: {qp_parts}). What is left is interpreter "
            "overhead, not arithmetic: docs/peers.md's lean numpy step (no validation, no limits object, no "
            "trace) is ~18 µs on the paper arm, a compiled step 4–8 µs; 10 × `mj_step` needs the latter."
        )
    if not met.get("qp_over_pinv_outer", True):
        fast = _fastest(rows, "paper_arm", "outer")
        pinv = median("paper_arm", "outer", "pseudoinverse")
        qp = median("paper_arm", "outer", fast)
        solve_us = qp_stages.get("solve", float("nan"))
        out.append(
            f"- **`qp_over_pinv_outer` = {ratios['qp_over_pinv_outer']:.2f}**: the pseudoinverse outer loop is "
            f"{pinv:.1f} µs (the command, the gradient, one 2 × 2 LU solve, four products); the {fast} outer "
            f"loop is {qp:.1f} µs, of which the backend call is {solve_us:.1f} µs. 1.2 × would leave "
            f"{0.2 * pinv:.1f} µs beyond the pseudoinverse's own work for the limits, the assembly, the "
            f"validation of the problem, the backend and the check of the answer together (measured [µs]: "
            f"{qp_parts}): "
            + (
                "the backend call alone exceeds it."
                if solve_us > 0.2 * pinv
                else "less than those stages need together."
            )
            + " The ratio is bounded below by (pseudoinverse work + solver call) / pseudoinverse work as "
            "long as both are Python."
        )
    if not met.get("mink_over_redqp_outer", True):
        mk = median("paper_arm", "mink_solve_ik", "mink/daqp")
        ours = median("paper_arm", "mink_problem", "qp/daqp")
        out.append(
            f"- **`mink_over_redqp_outer` = {ratios['mink_over_redqp_outer']:.2f}**: `mink.solve_ik` takes "
            f"{mk:.1f} µs, redqp's whole QP outer step on the same problem {ours:.1f} µs; 3 × needs "
            f"{mk / 3:.1f} µs. The remaining gap is the stage costs of the QP outer step above (the validation "
            "and feasibility check that mink does not do, and the limit evaluation)."
        )
    for key, backend in (("osqp_over_daqp_outer", "osqp"), ("proxsuite_over_daqp_outer", "proxqp")):
        if not met.get(key, True):
            out.append(
                f"- **`{key}` = {ratios[key]:.2f}**: the {backend} backend's own iterations dominate "
                f"({median('paper_arm', 'outer', f'qp/{backend}'):.1f} µs against "
                f"{median('paper_arm', 'outer', 'qp/daqp'):.1f} µs for daqp)."
            )
    if not met.get("realtime_factor_paper", True):
        rt = doc["realtime"]
        per: dict[str, list[float]] = {}
        for run in rt.get("per_run", []):
            acc = per.setdefault(run["method"], [0.0, 0.0])
            acc[0] += run["simulated_s"]
            acc[1] += run["wall_s"]
        parts = ", ".join(
            f"{method} {wall:.1f} s for {sim:.0f} simulated s ({sim / wall:.0f} ×)"
            for method, (sim, wall) in per.items()
        )
        out.append(
            f"- **`realtime_factor_paper` = {ratios['realtime_factor_paper']:.1f}**: {rt['simulated_s']:.0f} "
            f"simulated s took {rt['wall_s']:.1f} s of one core ({parts}). 30 × means at most "
            f"{1e6 / 30 / 1000:.0f} µs per 1 ms control step *including* the runner's checks, cost evaluation and "
            "trace recording (the `runner step` rows above); the mink runs alone, a quarter of the comparison, "
            "cost more than that per step in `mink.solve_ik` itself."
        )
    return out


def _full_steps(doc: dict[str, Any]) -> list[str]:
    rows = doc["results"]
    labels: list[str] = []
    for r in rows:
        if r["kind"] == "full_step" and _label(r) not in labels:
            labels.append(_label(r))
    header = ["model", "n", "`mj_step`", *labels, "fastest qp / `mj_step`"]
    body = []
    for model in _models(doc):
        mj = _find(rows, model, "mj_step", "mj_step")
        if mj is None:
            continue
        fast = _fastest(rows, model, "full_step")
        fast_row = _find(rows, model, "full_step", fast)
        ratio = float("nan") if fast_row is None else fast_row["median_us"] / mj["median_us"]
        body.append(
            [
                model,
                str(mj["n"]),
                _cell(mj),
                *[_cell(_find(rows, model, "full_step", lab)) for lab in labels],
                f"{ratio:.1f} ({fast})",
            ]
        )
    return _table(header, body)


def _outer(doc: dict[str, Any]) -> list[str]:
    rows = doc["results"]
    models = _models(doc)
    labels: list[str] = []
    for r in rows:
        if r["kind"] == "outer" and _label(r) not in labels:
            labels.append(_label(r))
    body = []
    for lab in labels:
        cells = [lab]
        for model in models:
            row = _find(rows, model, "outer", lab)
            cell = _cell(row)
            if row is not None and row.get("fallbacks"):
                cell += f" [{row['fallbacks']}/{row['states']} fallbacks]"
            cells.append(cell)
        body.append(cells)
    for kind, lab in (
        ("mink_problem", "qp/daqp"),
        ("mink_outer", "mink/daqp"),
        ("mink_solve_ik", "mink/daqp"),
        ("inner", "inner"),
    ):
        name = {
            "mink_problem": "qp/daqp on mink's problem",
            "mink_outer": "MinkResolver step (daqp)",
            "mink_solve_ik": "`mink.solve_ik` alone (daqp)",
            "inner": "inner loop (11)",
        }[kind]
        body.append([name, *[_cell(_find(rows, m, kind, lab)) for m in models]])
    return _table(["outer loop", *models], body)


def _realtime(doc: dict[str, Any]) -> list[str]:
    rt = doc["realtime"]
    per: dict[str, list[float]] = {}
    for run in rt.get("per_run", []):
        acc = per.setdefault(run["method"], [0.0, 0.0, 0])
        acc[0] += run["simulated_s"]
        acc[1] += run["wall_s"]
        acc[2] += 1
    body = [
        [method, str(int(n)), f"{sim:.1f}", f"{wall:.2f}", f"{sim / wall:.1f}", f"{1e6 * wall / (sim * 1e3):.0f}"]
        for method, (sim, wall, n) in per.items()
    ]
    body.append(
        [
            "**all**",
            str(rt["runs"]),
            f"**{rt['simulated_s']:.1f}**",
            f"**{rt['wall_s']:.2f}**",
            f"**{rt['factor']:.1f}**",
            f"{1e6 * rt['wall_s'] / (rt['simulated_s'] * 1e3):.0f}",
        ]
    )
    return _table(["method", "runs", "simulated [s]", "wall [s]", "real-time factor", "µs per control step"], body)


def _before_after(doc: dict[str, Any], baseline: dict[str, Any]) -> list[str]:
    rows, before = doc["results"], baseline["results"]
    body = []
    for model in _models(doc):
        for kind, lab in (
            ("mj_step", "mj_step"),
            ("outer", "pseudoinverse"),
            ("outer", "qp/daqp"),
            ("outer", "qp/osqp"),
            ("outer", "qp/proxqp"),
            ("mink_problem", "qp/daqp"),
            ("inner", "inner"),
            ("full_step", "pseudoinverse"),
            ("full_step", "qp/daqp"),
            ("runner_step", "pseudoinverse"),
            ("runner_step", "qp/daqp"),
        ):
            a, b = _find(before, model, kind, lab), _find(rows, model, kind, lab)
            if a is None or b is None:
                continue
            body.append(
                [model, kind, lab, _us(a["median_us"]), _us(b["median_us"]), f"{a['median_us'] / b['median_us']:.1f} ×"]
            )
    return _table(["model", "quantity", "method", "before [µs]", "after [µs]", "speed-up"], body, "lllrrr")


# -- the plot ---------------------------------------------------------------------------------------


def step_time_figure(doc: dict[str, Any]) -> Figure:
    """Median time [µs] against n for the planar chains: outer loops (left), full steps (right)."""
    rows = doc["results"]
    chains = sorted((planar_links(m) or 0, m) for m in _models(doc) if planar_links(m))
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
            ys = [_median(rows, m, kind, lab) for _, m in chains]
            if any(math.isfinite(y) for y in ys):
                dash = "--" if kind.startswith("mink") else "-"
                left.plot(ns, ys, dash, marker="o", ms=3, lw=1.2, label=name)
        left.set_title("outer-loop step (joint-limit box for the QPs)")
        full_labels = sorted({_label(r) for r in rows if r["kind"] == "full_step"})
        for lab in full_labels:
            right.plot(ns, [_median(rows, m, "full_step", lab) for _, m in chains], marker="o", ms=3, lw=1.2, label=lab)
        right.plot(
            ns,
            [_median(rows, m, "mj_step", "mj_step") for _, m in chains],
            "k--",
            marker="s",
            ms=3,
            lw=1.2,
            label="bare mj_step",
        )
        right.plot(
            ns,
            [10 * _median(rows, m, "mj_step", "mj_step") for _, m in chains],
            "k:",
            lw=1.0,
            label="10 × mj_step (target)",
        )
        right.set_title("full two-loop control step")
        for ax in (left, right):
            ax.set_xlabel("planar chain links n")
            ax.set_ylabel("median time [µs]")
            ax.set_yscale("log")
            ax.set_xticks(ns)
            ax.legend(loc="upper left", ncols=2, frameon=False)
    return fig


def _median(rows: list[Row], model: str, kind: str, label: str) -> float:
    row = _find(rows, model, kind, label)
    return float("nan") if row is None else float(row["median_us"])


# -- the whole report -------------------------------------------------------------------------------


def render(doc: dict[str, Any], baseline: dict[str, Any] | None = None) -> str:
    """The report's Markdown."""
    lines = [
        "# Performance: the control step, timed side by side with its peers",
        "",
        f"Regenerate with `make bench`, i.e. `{COMMAND}` (a few minutes; `redqp bench --quick` is the "
        "30-second smoke version the test suite runs). Everything below is computed from `bench.json`"
        + (" and `baseline.json`" if baseline is not None else "")
        + " alone.",
        "",
        "All times are medians (99th percentile in parentheses) in µs, measured in one process in one run. "
        "Quantities that are compared were measured *interleaved*: in alternating blocks of consecutive calls, "
        "so that each call runs as warm as in a control loop while a change of machine load affects all of "
        "them alike; ratios are ratios of medians from the same run. The machine has 2 cores and other work "
        "may have been running (load averages below): absolute numbers move by tens of percent between runs, "
        "ratios much less.",
        "",
        *_metadata(doc),
        "",
        "## Targets",
        "",
        *_targets(doc, baseline),
        "",
    ]
    obstacles = _obstacles(doc)
    if obstacles:
        lines += ["### What stands in the way of the targets not met", "", *obstacles, ""]
    lines += [
        "## Where the time of one step goes",
        "",
        "One control period as `redqp.simulation.simulate` runs it, split into its stages (each bracketed by "
        "`perf_counter_ns` inside the step): *measure* reads `q, q̇` from the plant's `MjData` (and the sensor "
        "model), *reference* samples the trajectory, *kinematics* is the controller model's `x`, `J` (one "
        "`mj_kinematics` + `mj_comPos` + `mj_jacSite`), *outer* the resolver, *inner* the torque of eq. (11) "
        "(one `mj_comVel` + `mj_rne` with accelerations, reusing the position stage of the kinematics), *plant* "
        "the saturation and `mj_step`. The *runner step* is a whole `simulate` run divided by its steps: the "
        "full step plus the divergence checks, the secondary cost and the trace recording.",
        "",
        *_breakdown(doc),
        "## The full step per model",
        "",
        "The full two-loop step (no trace recording) next to the bare `mj_step` of the plant, from the state "
        "the step starts in; the QP methods with the joint position limit as constraint.",
        "",
        *_full_steps(doc),
        "",
        f"![step time against n]({PLOT})",
        "",
        "## Outer loops, every method and backend",
        "",
        "One `resolve` on closed-loop states of the model under `qp` (recorded once, replayed in order so "
        "warm starts see consecutive states). QP methods: joint position limit (γ = 0.95) as constraint; "
        "osqp and proxqp through persistent, warm-started workspaces, daqp called on the workspace's own "
        "arrays, the other backends through `qpsolvers.solve_problem`. mink: `MinkResolver` (configuration "
        "limit γ = 0.95) and `mink.solve_ik` alone with its configuration already updated, against redqp's "
        "`qp` on the same problem (same limit, no secondary task) and backend.",
        "",
        *_outer(doc),
        "",
        "## Real-time factor of the paper comparison",
        "",
        f"Every run of `{doc['realtime']['comparison']}` built and simulated in this process, one after the "
        "other (writing traces and metrics excluded)"
        + (" — a subset under `--quick`" if doc["realtime"].get("subset") else "")
        + ":",
        "",
        *_realtime(doc),
        "",
    ]
    if baseline is not None:
        lines += [
            "## Before and after",
            "",
            "`baseline.json` is this benchmark run on the code before the fast path (same machine, same "
            f"benchmark, run just before `bench.json`; its date: {baseline['meta'].get('date', '?')}, its "
            f"commit: {baseline['meta'].get('git_commit', '?')}): that commit's `src/` with this "
            "benchmark's `src/redqp/bench/` and `cli.py` copied in, run as "
            "`PYTHONPATH=<that src> python -m redqp bench --json baseline.json`. `make bench` leaves it as "
            "it is.",
            "",
            *_before_after(doc, baseline),
            "",
        ]
    return "\n".join(lines).rstrip() + "\n"


def write_report(document: dict[str, Any], folder: Path) -> list[Path]:
    """Write ``folder/README.md`` and ``folder/step_time.png``; return their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    baseline_path = folder / BASELINE
    baseline = json.loads(baseline_path.read_text(encoding="utf-8")) if baseline_path.is_file() else None
    readme = folder / "README.md"
    readme.write_text(render(document, baseline), encoding="utf-8")
    plot = folder / PLOT
    with style():
        plot.write_bytes(png_bytes(step_time_figure(document)))
    return [readme, plot]
