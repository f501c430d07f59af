"""Sections that set runs side by side: methods against the pseudoinverse, tightened ranges, drives.

Each method is set against the pseudoinverse run for run, the tightened-range case is shown joint
by joint, and the drive records say what each plant's drive replaced.
"""

from __future__ import annotations

import json
import math

from redqp.costs.factory import cost_direction
from redqp.report.blocks import Block, Heading, Paragraph, Table
from redqp.report.claims import PAPER_METHOD
from redqp.report.data import LIMIT_TOLERANCE_DEG, ResultsData, has_ranges, num, timing_note, violation_cell
from redqp.report.figure_sections import cost_of
from redqp.report.runs import RunView
from redqp.resolvers.methods import QP_METHODS
from redqp.robots.drive import FROZEN_ACTION
from redqp.status import RunStatus


def comparison_section(data: ResultsData) -> list[Block]:
    """Every other outer loop against the pseudoinverse, run for run (same experiment, α and settings)."""
    blocks: list[Block] = []
    pairs = better_error = fixed_violation = violated = 0
    extra = data.swept_columns()
    swept = data.sweeps_samples(data.runs)
    for experiment in data.experiments():
        runs = data.first_samples([r for r in data.of(experiment) if r.status is RunStatus.OK])

        def key(r: RunView) -> tuple[object, ...]:
            return (r.alpha, *(r.row.get(c, "") for c in extra))

        reference = {key(r): r for r in runs if r.method == PAPER_METHOD}
        others = [r for r in runs if r.method != PAPER_METHOD and key(r) in reference]
        if not others:
            continue
        rows = []
        ranged = has_ranges(runs)
        for r in others:
            pinv = reference[key(r)]
            a, b = r.values, pinv.values
            e, e0 = a["max_error"], b["max_error"]
            v, v0 = math.degrees(a["max_limit_violation"]), math.degrees(b["max_limit_violation"])
            ratio = e / e0 if e0 > 0 else math.nan
            rows.append(
                (
                    f"{r.alpha:g}",
                    r.method,
                    f"{num(e, '.2e')} / {num(e0, '.2e')}",
                    num(ratio, ".3g"),
                    f"{num(a['cost_final'], '.4g')} ({num(a['cost_final'] - b['cost_final'], '+.3g')})",
                    *((f"{violation_cell(r)} / {violation_cell(pinv)}",) if ranged else ()),
                    f"{num(a['solve_time_median_us'], '.1f')} / {num(b['solve_time_median_us'], '.1f')}",
                )
            )
            if r.method in QP_METHODS:
                pairs += 1
                better_error += int(e <= e0)
                if v0 > LIMIT_TOLERANCE_DEG:
                    violated += 1
                    fixed_violation += int(v <= LIMIT_TOLERANCE_DEG)
        cost = cost_of(runs)
        blocks += [
            Heading(3, experiment),
            Table(
                (
                    "α",
                    "method",
                    "max error [m]: method / pinv",
                    "error ratio",
                    "H final (− pinv)",
                    *(("max violation [deg]: method / pinv",) if ranged else ()),
                    "solve median [µs]: method / pinv",
                ),
                tuple(rows),
                "Each method against the pseudoinverse at the same α; an error ratio below 1 "
                + ("and a smaller violation are better" if ranged else "is better (the arm has no joint ranges here)")
                + f"; for H ({cost or 'none'}) {cost_direction(cost)}."
                + timing_note(runs),
                key_columns=2,
                align="rlrrrr" + "r" * ranged,
            ),
        ]
    if not blocks:
        return []
    note = f" Where an experiment sweeps `{data.settings.samples}`, only its smallest value is shown." if swept else ""
    intro: list[Block] = [
        Paragraph(
            "Every other outer loop against the paper's pseudoinverse, run for run (same experiment, same α); "
            "QP outer loops take the joint-position limit as a constraint when their config says so." + note
        )
    ]
    if pairs:
        intro.append(
            Paragraph(
                f"Over {pairs} QP runs (`qp*` methods) with a pseudoinverse counterpart, the QP's largest error is "
                f"at most the pseudoinverse's in {better_error}. Where the pseudoinverse leaves a joint range by "
                f"more than {LIMIT_TOLERANCE_DEG:g}° ({violated} run{'s' * (violated != 1)}), the QP stays within "
                f"it in {fixed_violation}."
            )
        )
    return [Heading(2, "Outer loops against the pseudoinverse"), *intro, *blocks]


def tight_section(data: ResultsData) -> list[Block]:
    """Experiments with a tightened joint range: per run, the range each tightened joint reached and its violation."""
    blocks: list[Block] = []
    for experiment in data.experiments():
        runs = [r for r in data.of(experiment) if r.config is not None and r.config.robot.limits_deg]
        if not runs:
            continue
        limits = runs[0].config.robot.limits_deg or {}  # type: ignore[union-attr]
        text = ", ".join(f"{j} ∈ [{lo:g}°, {hi:g}°]" for j, (lo, hi) in limits.items())
        headers: list[str] = ["method", "α", "status"]
        for j in limits:
            headers += [f"{j} reached [deg]", f"{j} violation [deg]"]
        headers += ["max violation, any joint [deg]", "max error [m]", "H final", "saturated [%]"]
        rows = []
        inside = []
        for r in runs:
            cells = [r.method, f"{r.alpha:g}", r.status.value]
            s = r.summary
            for j, (lo, hi) in limits.items():
                if s is None or j not in s.joint_names:
                    cells += ["—", "—"]
                    continue
                k = s.joint_names.index(j)
                q_lo, q_hi = math.degrees(s.q_min[k]), math.degrees(s.q_max[k])
                cells += [f"{q_lo:.1f} … {q_hi:.1f}", num(max(lo - q_lo, q_hi - hi, 0.0), ".3g")]
            v = math.degrees(r.values["max_limit_violation"])
            if v <= LIMIT_TOLERANCE_DEG:
                inside.append(f"{r.method} (α = {r.alpha:g})")
            cells += [
                num(v, ".3g"),
                num(r.values["max_error"], ".2e"),
                num(r.values["cost_final"], ".4g"),
                num(100 * r.values["saturation_fraction"], ".1f"),
            ]
            rows.append(tuple(cells))
        blocks += [
            Heading(3, experiment),
            Paragraph(
                f"Tightened joint range: {text}. Runs that stay within {LIMIT_TOLERANCE_DEG:g}° of every range: "
                + (", ".join(inside) if inside else "none")
                + "."
            ),
            Table(
                tuple(headers),
                tuple(rows),
                "Per tightened joint: the range its angle covered during tracking and how far beyond its tightened "
                "range it went (0 = inside); then the largest violation over every joint. Lower is better.",
                key_columns=2,
                align="lrl" + "r" * (len(headers) - 3),
            ),
        ]
    if not blocks:
        return []
    return [Heading(2, "Tightened-limit case"), *blocks]


def _limit_text(rec: dict[str, object]) -> str:
    """The torque range of a drive record [N m]: ``±150``, ``[-10, 20]``, ``unbounded``, or ``—`` (frozen)."""
    lower, upper = rec.get("lower"), rec.get("upper")
    if rec.get("action") == FROZEN_ACTION:
        return "—"
    if lower is None and upper is None:
        return "unbounded"
    if isinstance(lower, (int, float)) and isinstance(upper, (int, float)) and lower == -upper:
        return f"±{upper:g}"
    return f"[{'−∞' if lower is None else f'{lower:g}'}, {'∞' if upper is None else f'{upper:g}'}]"


def _drive_rows(experiment: str, records: tuple[dict[str, object], ...]) -> list[tuple[str, ...]]:
    """One table row per joint: what the file declared and what the plant does instead."""
    rows: list[tuple[str, ...]] = []
    for rec in records:
        actuator = str(rec.get("actuator") or "—")
        detail = str(rec.get("detail") or "")
        rows.append(
            (
                experiment,
                str(rec.get("joint", "?")),
                f"{actuator} ({detail})" if detail else actuator,
                str(rec.get("action", "")),
                _limit_text(rec),
                str(rec.get("source") or ""),
            )
        )
    return rows


def drive_section(data: ResultsData) -> list[Block]:
    """What each plant's drive did to the file's actuators and joints (the trace's ``drive`` records)."""
    recorded = [r for r in data.runs if r.summary is not None and r.summary.drive]
    if not recorded:
        return []
    seen: dict[tuple[str, str], None] = {}
    rows: list[tuple[str, ...]] = []
    for r in recorded:
        assert r.summary is not None
        key = (r.experiment, json.dumps(r.summary.drive, sort_keys=True))  # the records as they were read
        if key in seen:
            continue
        seen[key] = None
        rows.extend(_drive_rows(r.experiment, r.summary.drive))
    return [
        Heading(2, "Plant drive"),
        Paragraph(
            "The plant is driven by one joint torque per joint, whatever actuators the model file declares: a "
            "gear-1 torque motor is kept; a servo or geared motor is not simulated and its joint gets a torque "
            "input bounded by the actuator's force range; joints the run does not control are frozen (removed "
            "from the model, their bodies welded at the reference position). One row per joint and experiment "
            "(runs of an experiment share their file)."
        ),
        Table(
            ("experiment", "joint", "file's actuator", "what the plant does", "torque range [N m]", "range from"),
            tuple(rows),
            "The drive records of the runs' traces.",
            key_columns=2,
        ),
    ]


__all__ = ["comparison_section", "drive_section", "tight_section"]
