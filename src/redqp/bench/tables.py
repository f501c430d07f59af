"""The performance report's tables, as Markdown lines, from the benchmark document.

Every function takes the JSON document written by ``redqp bench --json`` (its ``results`` read
through :class:`redqp.bench.rows.Rows`) and returns the Markdown lines of one table. Times are
medians with the 99th percentile in parentheses, in µs.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

from redqp.bench.cases import MODELS
from redqp.bench.rows import Row, Rows, label_of
from redqp.report.blocks import Table
from redqp.report.document import table_lines

Document = dict[str, Any]


def us(value: float | None, digits: int = 1) -> str:
    """A time [µs] with ``digits`` decimals; "–" for a missing or non-finite one."""
    if value is None or not math.isfinite(value):
        return "–"
    return f"{value:.{digits}f}"


def _cell(row: Row | None) -> str:
    return "–" if row is None else f"{us(row['median_us'])} ({us(row['p99_us'])})"


def markdown(header: Sequence[str], body: Iterable[Sequence[str]], align: str | None = None) -> list[str]:
    """Markdown lines of a table, numbers right-aligned (``align``: one ``l``/``r`` per column)."""
    table = Table(tuple(header), tuple(tuple(cells) for cells in body), align=align or "l" + "r" * (len(header) - 1))
    return table_lines(table)


def models(doc: Document) -> list[str]:
    """The benchmark models the document measured, in :data:`redqp.bench.cases.MODELS` order."""
    present = {row["model"] for row in doc["results"]}
    return [m for m in MODELS if m in present]


def per_method(realtime: dict[str, Any]) -> dict[str, tuple[float, float, int]]:
    """The real-time runs summed per method: (simulated s, wall s, runs), in the order first run."""
    out: dict[str, tuple[float, float, int]] = {}
    for run in realtime.get("per_run", []):
        sim, wall, count = out.get(run["method"], (0.0, 0.0, 0))
        out[run["method"]] = (sim + run["simulated_s"], wall + run["wall_s"], count + 1)
    return out


def metadata(doc: Document) -> list[str]:
    """The machine, the packages and the sampling of the run."""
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
    return markdown(["", ""], [(k, str(v)) for k, v in items], "ll")


def _loads(values: Sequence[float]) -> str:
    return ", ".join(f"{v:.2f}" for v in values) if values else "?"


def targets(doc: Document, baseline: Document | None) -> list[str]:
    """Every target with its bound, the measured ratio (and the baseline's) and the verdict."""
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
    return markdown(header, body, "lrr" + ("r" if baseline is not None else "") + "ll")


def breakdown(doc: Document) -> list[str]:
    """Per model: the stages of one step (and of the QP outer step) with their shares."""
    rows = Rows(doc["results"])
    out: list[str] = []
    for model in models(doc):
        labels = sorted(rows.labels("stage", model))
        if not labels:
            continue
        out += [f"**{model}** (medians [µs] of each stage, measured inside one step; share of their sum):", ""]
        stages = [
            r["stage"] for r in rows.rows if r["model"] == model and r["kind"] == "stage" and label_of(r) == labels[0]
        ]
        header = ["stage", *labels]
        body = []
        sums = {lab: sum(rows.median(model, "stage", lab, st) for st in stages) for lab in labels}
        for st in stages:
            cells = [st]
            for lab in labels:
                v = rows.median(model, "stage", lab, st)
                cells.append(f"{v:.1f} ({100 * v / sums[lab]:.0f} %)")
            body.append(cells)
        body.append(["**sum of the stages**", *[f"**{sums[lab]:.1f}**" for lab in labels]])
        body.append(["full step, timed whole", *[_cell(rows.get(model, "full_step", lab)) for lab in labels]])
        body.append(
            [
                "runner step: a whole run / its steps, a mean (+ checks, cost, trace recording)",
                *[_cell(rows.get(model, "runner_step", lab)) for lab in labels],
            ]
        )
        body.append(["bare `mj_step`", *[_cell(rows.get(model, "mj_step", "mj_step")) for _ in labels]])
        out += markdown(header, body)
        out.append("")
        qp_stages = [r for r in rows.rows if r["model"] == model and r["kind"] == "qp_stage"]
        if qp_stages:
            total = sum(r["median_us"] for r in qp_stages)
            out += [f"Inside the QP outer step ({label_of(qp_stages[0])}, the `QPResolver.on_stage` hook):", ""]
            out += markdown(
                ["stage", "median [µs]", "p99 [µs]", "share"],
                [
                    (r["stage"], us(r["median_us"]), us(r["p99_us"]), f"{100 * r['median_us'] / total:.0f} %")
                    for r in qp_stages
                ],
            )
            out.append("")
    return out


def full_steps(doc: Document) -> list[str]:
    """Per model: the bare ``mj_step``, every full step, and the fastest QP's ratio to ``mj_step``."""
    rows = Rows(doc["results"])
    labels = rows.labels("full_step")
    header = ["model", "n", "`mj_step`", *labels, "fastest qp / `mj_step`"]
    body = []
    for model in models(doc):
        mj = rows.get(model, "mj_step", "mj_step")
        if mj is None:
            continue
        fast = rows.fastest_qp(model, "full_step")
        fast_row = rows.get(model, "full_step", fast)
        ratio = float("nan") if fast_row is None else fast_row["median_us"] / mj["median_us"]
        body.append(
            [
                model,
                str(mj["n"]),
                _cell(mj),
                *[_cell(rows.get(model, "full_step", lab)) for lab in labels],
                f"{ratio:.1f} ({fast})",
            ]
        )
    return markdown(header, body)


#: The rows of the outer-loop table after the outer loops: (kind, label, name).
_PEER_ROWS = (
    ("mink_problem", "qp/daqp", "qp/daqp on mink's problem"),
    ("mink_outer", "mink/daqp", "MinkResolver step (daqp)"),
    ("mink_solve_ik", "mink/daqp", "`mink.solve_ik` alone (daqp)"),
    ("inner", "inner", "inner loop (11)"),
)


def outer(doc: Document) -> list[str]:
    """Every outer loop (and the mink peer and inner loop) on every model."""
    rows = Rows(doc["results"])
    names = models(doc)
    body = []
    for lab in rows.labels("outer"):
        cells = [lab]
        for model in names:
            row = rows.get(model, "outer", lab)
            cell = _cell(row)
            if row is not None and row.get("fallbacks"):
                cell += f" [{row['fallbacks']}/{row['states']} fallbacks]"
            cells.append(cell)
        body.append(cells)
    for kind, lab, name in _PEER_ROWS:
        body.append([name, *[_cell(rows.get(m, kind, lab)) for m in names]])
    return markdown(["outer loop", *names], body)


def realtime(doc: Document) -> list[str]:
    """The paper comparison's simulated and wall time per method, and the real-time factor."""
    rt = doc["realtime"]
    body = [
        [method, str(n), f"{sim:.1f}", f"{wall:.2f}", f"{sim / wall:.1f}", f"{1e6 * wall / (sim * 1e3):.0f}"]
        for method, (sim, wall, n) in per_method(rt).items()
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
    return markdown(["method", "runs", "simulated [s]", "wall [s]", "real-time factor", "µs per control step"], body)


#: The quantities compared before and after: (kind, label).
_BEFORE_AFTER = (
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
)


def batch_scaling(doc: Document) -> list[str]:
    """The batched engine per simulation-step by batch size, and its ratio to ``mj_step`` timed in the same rounds."""
    points = doc.get("batch_scaling", [])
    if not points:
        return ["(not measured)"]
    body = [
        (p["model"], p["method"], str(p["batch"]), us(p["us"], 2), f"{p['over_mj_step']:.2f}",
         "–" if p.get("backend_share") is None else f"{100 * p['backend_share']:.1f} %")
        for p in sorted(
            points, key=lambda p: (MODELS.index(p["model"]) if p["model"] in MODELS else 99, p["method"], p["batch"])
        )
    ]  # fmt: skip
    header = ("model", "method", "B", "µs per simulation-step", "× mj_step", "QP steps solved by DAQP")
    return markdown(header, body, "lllrrr")


def before_after(doc: Document, baseline: Document) -> list[str]:
    """The medians of ``baseline`` against ``doc``'s, with the speed-up."""
    rows, before = Rows(doc["results"]), Rows(baseline["results"])
    body = []
    for model in models(doc):
        for kind, lab in _BEFORE_AFTER:
            a, b = before.get(model, kind, lab), rows.get(model, kind, lab)
            if a is None or b is None:
                continue
            body.append(
                [model, kind, lab, us(a["median_us"]), us(b["median_us"]), f"{a['median_us'] / b['median_us']:.1f} ×"]
            )
    return markdown(["model", "quantity", "method", "before [µs]", "after [µs]", "speed-up"], body, "lllrrr")
