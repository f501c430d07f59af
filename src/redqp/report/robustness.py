r"""Robustness against a nominal experiment, from ``results.csv`` alone.

When the comparison has its nominal experiment (``report.nominal``, by default
:data:`NOMINAL`), every other
experiment is a scenario (a disturbance or a model error) and each of its groups is set against
the nominal group of the same method and α: the RMS-error ratio, the limit violations on the
plant, the torque saturation and the secondary cost. The analysis sentences are computed from
these numbers; the explanations of *why* are not computed and come from a hand-written
``notes.md`` in the results folder (one ``## <experiment>`` section per scenario), shown apart.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from redqp.costs.factory import cost_direction
from redqp.render.palette import method_color
from redqp.report.blocks import Block, FigureBlock, Heading, Paragraph, Table
from redqp.report.canvas import new_figure
from redqp.report.montecarlo import ALIKE, LIMIT_TOLERANCE_DEG, NOMINAL, Estimate, Group, fmt, status_cell
from redqp.status import RunStatus


def read_notes(root: Path) -> dict[str, str]:
    """``notes.md`` of a results folder: ``{experiment: text}``; text before any ``##`` heading is ``""``.

    Each ``## name`` heading starts the notes of experiment ``name``; paragraphs are joined with a space.
    """
    path = root / "notes.md"
    if not path.is_file():
        return {}
    notes: dict[str, list[str]] = {}
    current = ""
    for line in path.read_text(encoding="utf-8").splitlines():
        match = re.fullmatch(r"##\s+(\S+)\s*", line)
        if match:
            current = match.group(1)
            continue
        if line.startswith("#"):
            continue
        notes.setdefault(current, []).append(line.strip())
    return {k: " ".join(" ".join(v).split()) for k, v in notes.items() if " ".join(v).strip()}


@dataclass(frozen=True)
class _Pair:
    """A scenario group against its nominal counterpart."""

    group: Group
    nominal: Group

    def ratio(self) -> float:
        e, e0 = self.group.estimate("rms_error").mean, self.nominal.estimate("rms_error").mean
        return e / e0 if e0 > 0 else math.nan


def _pairs(groups: Sequence[Group], experiment: str, nominal_name: str = NOMINAL) -> list[_Pair]:
    nominal = {(g.method, g.alpha, g.settings): g for g in groups if g.experiment == nominal_name}
    out = []
    for g in groups:
        ref = nominal.get((g.method, g.alpha, g.settings))
        if g.experiment == experiment and ref is not None:
            out.append(_Pair(g, ref))
    return out


def _m(value: float) -> str:
    """A length in the unit that keeps it readable: µm below 1 mm, mm below 1 m."""
    if math.isnan(value):
        return "—"
    size = abs(value)
    if 0 < size < 1e-3:
        return f"{value * 1e6:.3g} µm"
    if 0 < size < 1.0:
        return f"{value * 1e3:.3g} mm"
    return f"{value:.3g} m"


def _ratio_text(ratio: float) -> str:
    if math.isnan(ratio):
        return "×—"
    return f"×{ratio:,.0f}" if ratio >= 100 else "×" + fmt(ratio, ".3g")


def _signed_m(value: float) -> str:
    return ("+" if value >= 0 else "−") + _m(abs(value))


def _error_sentence(pairs: Sequence[_Pair]) -> str:
    """Which method's RMS error grows most and least over its own nominal run, in metres."""
    items = []
    for p in pairs:
        e, e0 = p.group.estimate("rms_error"), p.nominal.estimate("rms_error")
        if e.n and e0.n and math.isfinite(e.mean) and math.isfinite(e0.mean):
            items.append((p, e, e0.mean))
    if not items:
        return "No RMS error can be set against the nominal runs."
    means = [e.mean for _, e, _ in items]
    ratios = [r for r in (p.ratio() for p, _, _ in items) if math.isfinite(r)]
    ratio_text = f"{_ratio_text(min(ratios))} to {_ratio_text(max(ratios))}" if ratios else "×—"
    if ratios and len(ratios) == len(items) and min(ratios) > 1 / ALIKE and max(ratios) < ALIKE:
        return f"No method's RMS error changes by more than {100 * (ALIKE - 1):.0f} % ({ratio_text} against nominal)."
    if min(means) > 0 and max(means) / min(means) < ALIKE:
        low, high = min(e0 for _, _, e0 in items), max(e0 for _, _, e0 in items)
        nominal = _m(low) if _m(low) == _m(high) else f"{_m(low)} to {_m(high)}"
        return (
            f"Every method ends at about the same RMS error, {_m(float(np.mean(means)))} (nominal {nominal}; "
            f"{ratio_text})."
        )
    worst = max(items, key=lambda item: item[1].mean - item[2])
    best = min(items, key=lambda item: item[1].mean - item[2])
    text = (
        f"The RMS error grows most for {worst[0].group.method}: {_m(worst[2])} → {_m(worst[1].mean)} "
        f"({_signed_m(worst[1].mean - worst[2])}), and least for {best[0].group.method}: {_m(best[2])} → "
        f"{_m(best[1].mean)} ({_signed_m(best[1].mean - best[2])}); against nominal {ratio_text}"
    )
    if worst[1].n > 1 and best[1].n > 1:
        overlap = max(worst[1].low, best[1].low) <= min(worst[1].high, best[1].high)
        text += (
            "; the two 95 % intervals overlap, so the difference is within the seed-to-seed spread"
            if overlap
            else "; their 95 % intervals do not overlap"
        )
    return text + "."


def _limit_sentence(pairs: Sequence[_Pair]) -> str:
    leaving = []
    for p in pairs:
        v = p.group.estimate("max_limit_violation")
        v0 = p.nominal.estimate("max_limit_violation").mean
        if v.mean > LIMIT_TOLERANCE_DEG or v0 > LIMIT_TOLERANCE_DEG:
            leaving.append(f"{p.group.method} {fmt(v0, '.3g')}° → {fmt(v.mean, '.3g')}°")
    if not leaving:
        return f"No method's plant leaves a joint range by more than {LIMIT_TOLERANCE_DEG:g}°, as in the nominal runs."
    return "Largest joint-range violation on the plant (nominal → here, mean over seeds): " + ", ".join(leaving) + "."


def _saturation_sentence(pairs: Sequence[_Pair]) -> str:
    values = [
        (p.group.method, p.nominal.estimate("saturation_fraction").mean, p.group.estimate("saturation_fraction").mean)
        for p in pairs
    ]
    values = [(m, s0, s) for m, s0, s in values if s > 0 or s0 > 0]
    if not values:
        return "No motor saturates."
    shown = {(fmt(s0, ".3g"), fmt(s, ".3g")) for _, s0, s in values}
    if len(shown) == 1 and len(values) == len(pairs):
        s0_text, s_text = shown.pop()
        return f"Steps with a saturated motor, for every method: {s0_text} % nominal → {s_text} % here."
    items = [f"{m} {fmt(s0, '.3g')} % → {fmt(s, '.3g')} %" for m, s0, s in values]
    return "Steps with a saturated motor (nominal → here): " + ", ".join(items) + "."


def _cost_sentence(pairs: Sequence[_Pair]) -> str:
    changes = []
    for p in pairs:
        h, h0 = p.group.estimate("cost_final").mean, p.nominal.estimate("cost_final").mean
        if math.isfinite(h) and math.isfinite(h0) and h0 != 0:
            changes.append((100.0 * (h - h0) / abs(h0), p.group.method))
    if not changes:
        return ""
    low, high = min(changes), max(changes)
    costs = {r.row.get("cost") or "" for p in pairs for r in p.group.runs}
    direction = cost_direction(costs.pop()) if len(costs) == 1 else ""
    why = f" ({direction})" if direction else ""
    if max(abs(low[0]), abs(high[0])) < 1.0:
        return "The final secondary cost H stays within 1 % of nominal for every method."
    if high[0] - low[0] < 0.5:
        return f"The final secondary cost H changes by {fmt(low[0], '+.3g')} % for every method against nominal{why}."
    return (
        f"The final secondary cost H changes by {fmt(low[0], '+.3g')} % ({low[1]}) to {fmt(high[0], '+.3g')} % "
        f"({high[1]}) against nominal{why}."
    )


def _failure_sentence(pairs: Sequence[_Pair]) -> str:
    bad = [
        (p.group.method, status_cell(p.group))
        for p in pairs
        if any(r.row.get("status") != RunStatus.OK.value for r in p.group.runs)
    ]
    return "Runs not ok: " + "; ".join(f"{m}: {s}" for m, s in bad) + "." if bad else ""


def scenario_paragraph(pairs: Sequence[_Pair]) -> str:
    """The computed facts of one scenario at one α: error growth, limits, saturation, cost, failures."""
    parts = [_error_sentence(pairs), _limit_sentence(pairs), _saturation_sentence(pairs), _cost_sentence(pairs)]
    parts.append(_failure_sentence(pairs))
    return " ".join(p for p in parts if p)


def robustness_figure(groups: Sequence[Group], experiments: Sequence[str]) -> Figure:
    """Mean RMS error per scenario and method (log scale), 95 % intervals as whiskers; one panel per α."""
    alphas = list(dict.fromkeys(g.alpha for g in groups))
    methods = list(dict.fromkeys(g.method for g in groups))
    fig = new_figure(9.5, 2.9 * len(alphas) + 0.4)
    axes = np.atleast_1d(fig.subplots(len(alphas), 1, sharex=True, squeeze=False)[:, 0])
    width = 0.8 / max(len(methods), 1)
    for ax, alpha in zip(axes, alphas, strict=True):
        for k, method in enumerate(methods):
            xs, ys, lo, hi = [], [], [], []
            for i, experiment in enumerate(experiments):
                g = next((g for g in groups if (g.experiment, g.method, g.alpha) == (experiment, method, alpha)), None)
                est = g.estimate("rms_error") if g is not None else Estimate(0, math.nan, math.nan)
                if est.n == 0 or not est.mean > 0:
                    continue
                xs.append(i + (k - (len(methods) - 1) / 2) * width)
                ys.append(est.mean)
                half = 0.0 if math.isnan(est.half_width) else est.half_width
                lo.append(min(half, 0.999 * est.mean))
                hi.append(half)
            if xs:
                ax.bar(xs, ys, width=width, color=method_color(method), label=method)
                ax.errorbar(xs, ys, yerr=[lo, hi], fmt="none", ecolor="0.15", elinewidth=0.8, capsize=1.5)
        ax.set_yscale("log")
        ax.set_ylabel("RMS error [m]")
        ax.set_title(f"α = {alpha:g}")
    axes[-1].set_xticks(range(len(experiments)), experiments, rotation=20, ha="right")
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return fig


def _matrix(
    groups: Sequence[Group], experiments: Sequence[str], column: str, spec: str, with_ratio: bool, nominal_name: str
) -> tuple[tuple[str, ...], ...]:
    """Rows ``(experiment, α, one cell per method)``: the metric's mean, nominal first, then each scenario."""
    methods = list(dict.fromkeys(g.method for g in groups))
    alphas = list(dict.fromkeys(g.alpha for g in groups))
    nominal = {(g.method, g.alpha): g for g in groups if g.experiment == nominal_name}
    rows = []
    for experiment in [nominal_name, *(e for e in experiments if e != nominal_name)]:
        for alpha in alphas:
            found = {g.method: g for g in groups if (g.experiment, g.alpha) == (experiment, alpha)}
            if not found:
                continue
            cells = []
            for method in methods:
                g = found.get(method)
                if g is None:
                    cells.append("—")
                    continue
                text = fmt(g.estimate(column).mean, spec)
                ref = nominal.get((method, alpha))
                if with_ratio and experiment != nominal_name and ref is not None:
                    text += f" ({_ratio_text(_Pair(g, ref).ratio())})"
                cells.append(text)
            rows.append((experiment, f"{alpha:g}", *cells))
    return tuple(rows)


#: The scenario-by-method tables: (metric column, number format, with the ratio to nominal, caption).
_MATRICES = (
    (
        "rms_error",
        ".2e",
        True,
        "Mean RMS error [m] per scenario and method, with its ratio to the same method's nominal run; lower is "
        "better, a ratio near 1 means the method is insensitive to that disturbance.",
    ),
    (
        "max_limit_violation",
        ".3g",
        False,
        "Mean over seeds of the largest joint-range violation on the plant [deg]; 0 is best (the plant stayed "
        "inside every joint range).",
    ),
)


def robustness_section(groups: Sequence[Group], notes: dict[str, str], nominal: str = NOMINAL) -> list[Block]:
    """The scenarios against the ``nominal`` experiment: a ratio matrix, a figure, and per scenario computed facts."""
    experiments = list(dict.fromkeys(g.experiment for g in groups))
    if nominal not in experiments:
        return []
    scenarios = [e for e in experiments if e != nominal]
    methods = list(dict.fromkeys(g.method for g in groups))
    alphas = list(dict.fromkeys(g.alpha for g in groups))
    blocks: list[Block] = [
        Heading(2, "Robustness against the nominal runs"),
        Paragraph(
            f"Every experiment but `{nominal}` adds one disturbance or model error to it. Each method is set against "
            "its own nominal run at the same α (means over seeds where seeds are swept). The sentences under each "
            "scenario are computed from `results.csv`; the paragraphs marked **Why** are hand-written explanations "
            "(`notes.md` in this folder), not measurements."
        ),
    ]
    if notes.get(""):
        blocks.append(Paragraph(f"**Why** (hand-written, `notes.md`): {notes['']}"))
    for column, spec, with_ratio, caption in _MATRICES:
        rows = _matrix(groups, experiments, column, spec, with_ratio=with_ratio, nominal_name=nominal)
        blocks.append(Table(("scenario", "α", *methods), rows, caption))
    blocks.append(
        FigureBlock(
            "figures/robustness_rms.png",
            "robustness: RMS error per scenario",
            "Bars: mean RMS task error [m] per scenario (x axis) and method (colour), log scale, one panel per α; "
            "whiskers: the 95 % interval over seeds; lower is better.",
            draw=lambda: robustness_figure(groups, experiments),
        )
    )
    for experiment in scenarios:
        blocks.append(Heading(3, experiment))
        for alpha in alphas:
            pairs = [p for p in _pairs(groups, experiment, nominal) if p.group.alpha == alpha]
            if pairs:
                prefix = f"**α = {alpha:g}.** " if len(alphas) > 1 else ""
                blocks.append(Paragraph(prefix + scenario_paragraph(pairs)))
        if notes.get(experiment):
            blocks.append(Paragraph(f"**Why** (hand-written, `notes.md`): {notes[experiment]}"))
    return blocks


__all__ = ["read_notes", "robustness_figure", "robustness_section", "scenario_paragraph"]
