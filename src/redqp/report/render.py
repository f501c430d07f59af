"""Write ``report.md``, a self-contained ``report.html`` and ``figures/*.png`` for a results folder.

The report is a pure function of the folder's ``results.csv``, ``metadata.json`` and traces (the
stroboscopic figures rebuild each arm from the config stored in its trace): :func:`render_report`
run twice on the same folder writes the same bytes. Both documents come from one list of blocks
(headings, paragraphs, tables, figures), each table and figure followed by a one-line caption
saying what it shows and which way is better.
"""

from __future__ import annotations

import base64
import html
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from pydantic import ValidationError

from redqp.config.schema import RunConfig
from redqp.errors import RedqpError, ResultsError
from redqp.report import figures
from redqp.report.blocks import Block, FigureBlock, Heading, Paragraph, Table
from redqp.report.claims import PAPER_COSTS, PAPER_METHOD, paper_claims
from redqp.report.figures import RunView
from redqp.report.montecarlo import SEED, group_runs, has_seed_axis, monte_carlo_section, read_notes, robustness_section
from redqp.results.store import COLUMNS, ResultsStore, atomic_write, parse_float
from redqp.simulation.trace import Trace

#: Which way is better for each secondary cost.
COST_DIRECTION: dict[str, str] = {
    "joint_limits": "lower is farther from the joint limits (better)",
    "potential_energy": "neither way is better: the sign of α chooses the direction",
    "manipulability": "higher is farther from singularities (better)",
}
#: A plant within this much of its joint range [deg] counts as respecting it in the summaries.
LIMIT_TOLERANCE_DEG = 0.1
_STORE_COLUMNS = set(COLUMNS)
RECONSTRUCTED = (
    "The paper's experiments run on reconstructed parameters (`docs/reconstruction.md`): the "
    "arm's dynamic parameters, joint ranges and torque limits, the circles and the initial configurations are "
    "reconstructions; the gains and α values are the paper's. Every number below is measured on the MuJoCo plant "
    "on those parameters."
)


# ---------------------------------------------------------------------------------------------
# Document blocks (defined in redqp.report.blocks)


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def to_markdown(blocks: Sequence[Block]) -> str:
    """The blocks as GitHub-flavoured Markdown."""
    out: list[str] = []
    for block in blocks:
        if isinstance(block, Heading):
            out.append(f"{'#' * block.level} {block.text}\n")
        elif isinstance(block, Paragraph):
            out.append(block.text + "\n")
        elif isinstance(block, Table):
            out.append("| " + " | ".join(_md_cell(h) for h in block.headers) + " |")
            out.append("|" + "|".join("---" for _ in block.headers) + "|")
            out.extend("| " + " | ".join(_md_cell(c) for c in row) + " |" for row in block.rows)
            out.append("")
            out.append(f"*{block.caption}*\n")
        else:
            out.append(f"![{block.alt}]({block.path})\n")
            out.append(f"*{block.caption}*\n")
    return "\n".join(out).rstrip() + "\n"


_CODE = re.compile(r"`([^`]+)`")
_BOLD = re.compile(r"\*\*([^*]+)\*\*")


def _inline(text: str) -> str:
    escaped = html.escape(text, quote=False)
    escaped = _CODE.sub(r"<code>\1</code>", escaped)
    return _BOLD.sub(r"<strong>\1</strong>", escaped)


_CSS = """
body { font-family: -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; max-width: 1100px;
       margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.86em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.55em; text-align: left; }
th { background: #f3f3f3; }
tr:nth-child(even) td { background: #fafafa; }
img { max-width: 100%; }
p.caption { font-style: italic; color: #555; margin-top: 0.2em; }
code { background: #f3f3f3; padding: 0 0.2em; }
"""


def to_html(blocks: Sequence[Block], root: Path, title: str) -> str:
    """The blocks as one HTML file, figures embedded as base64 PNG."""
    out = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{_CSS}</style>",
        "</head>",
        "<body>",
    ]
    for block in blocks:
        if isinstance(block, Heading):
            out.append(f"<h{block.level}>{_inline(block.text)}</h{block.level}>")
        elif isinstance(block, Paragraph):
            out.append(f"<p>{_inline(block.text)}</p>")
        elif isinstance(block, Table):
            out.append("<table>")
            out.append("<tr>" + "".join(f"<th>{_inline(h)}</th>" for h in block.headers) + "</tr>")
            out.extend("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in row) + "</tr>" for row in block.rows)
            out.append("</table>")
            out.append(f'<p class="caption">{_inline(block.caption)}</p>')
        else:
            data = base64.b64encode((root / block.path).read_bytes()).decode("ascii")
            out.append(f'<p><img alt="{html.escape(block.alt)}" src="data:image/png;base64,{data}"></p>')
            out.append(f'<p class="caption">{_inline(block.caption)}</p>')
    out += ["</body>", "</html>"]
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------------------------
# Loading


@dataclass
class ResultsData:
    """What a report is made from."""

    root: Path
    rows: list[dict[str, str]]
    columns: list[str]
    metadata: dict[str, object]
    runs: list[RunView]
    notes: dict[str, str] = field(default_factory=dict)

    def experiments(self) -> list[str]:
        return list(dict.fromkeys(r.experiment for r in self.runs))

    def of(self, experiment: str) -> list[RunView]:
        return [r for r in self.runs if r.experiment == experiment]


def load_results(root: str | Path) -> ResultsData:
    """Read a results folder: rows, metadata, and each run's trace and stored config.

    Raises:
        ResultsError: There is no ``results.csv``, or a trace cannot be read.
    """
    store = ResultsStore(root)
    if not store.results_csv.is_file():
        raise ResultsError(f"{store.root}: no results.csv; run `redqp run CONFIG --out {store.root}` first")
    rows = store.read_rows()
    missing = [c for c in COLUMNS if c not in store.columns()]
    if missing:
        raise ResultsError(
            f"{store.results_csv}: columns {missing} are missing; allowed: a results.csv written by `redqp run`"
        )
    runs = []
    for row in rows:
        trace = None
        config = None
        if row.get("trace") and (store.root / row["trace"]).is_file():
            trace = Trace.load(store.root / row["trace"])
            try:
                config = RunConfig.model_validate(trace.meta.get("config", {}))
            except ValidationError:
                config = None
        runs.append(
            RunView(row["run"], row["experiment"], row["method"], parse_float(row["alpha"]), row, trace, config)
        )
    return ResultsData(store.root, rows, store.columns(), store.read_metadata(), runs, read_notes(store.root))


# ---------------------------------------------------------------------------------------------
# Sections


def _num(value: float, spec: str) -> str:
    if math.isnan(value):
        return "—"
    if value == 0:
        return "0"
    return format(value, spec)


def _metadata_section(data: ResultsData) -> list[Block]:
    meta = data.metadata
    packages = meta.get("packages")
    backends = meta.get("backends")
    packages = packages if isinstance(packages, dict) else {}
    backends = backends if isinstance(backends, dict) else {}
    rows = [
        ("redqp version", str(meta.get("redqp", "unknown"))),
        ("git commit", str(meta.get("git_commit", "unknown"))),
        ("date of the runs", str(meta.get("date", "unknown"))),
        ("CPU", str(meta.get("cpu", "unknown"))),
        ("platform", str(meta.get("platform", "unknown"))),
        ("Python", str(meta.get("python", "unknown"))),
    ]
    rows += [(str(name), str(version)) for name, version in sorted(packages.items())]
    rows += [(f"qpsolvers backend {name}", str(v)) for name, v in sorted(backends.items())]
    return [
        Heading(2, "Metadata"),
        Table(
            ("item", "value"),
            tuple(rows),
            "Where and with what the results were produced, recorded when the runs were executed "
            "(regenerating the report does not change it).",
        ),
    ]


_METRIC_HEADERS = (
    "run",
    "method",
    "solver",
    "α",
    "status",
    "RMS error [m]",
    "max error [m]",
    "final error [m]",
    "H initial",
    "H final",
    "max limit violation [rad]",
    "saturated [%]",
    "solver failures",
    "solve median [µs]",
    "wall [s]",
)


def _metric_row(run: RunView) -> tuple[str, ...]:
    r = run.row
    f = parse_float
    return (
        run.name,
        run.method,
        r.get("solver") or "—",
        f"{run.alpha:g}",
        r.get("status", ""),
        _num(f(r["rms_error"]), ".2e"),
        _num(f(r["max_error"]), ".2e"),
        _num(f(r["final_error"]), ".2e"),
        _num(f(r["cost_initial"]), ".4g"),
        _num(f(r["cost_final"]), ".4g"),
        _num(f(r["max_limit_violation"]), ".3g"),
        _num(100 * f(r["saturation_fraction"]), ".1f"),
        r.get("solver_failures") or "0",
        _num(f(r["solve_time_median_us"]), ".1f"),
        _num(f(r["wall_s"]), ".2f"),
    )


def _cost_of(runs: Sequence[RunView]) -> str:
    return next((r.row.get("cost") for r in runs if r.row.get("cost")), "") or ""


def _transient_of(runs: Sequence[RunView]) -> float:
    values = [parse_float(r.row.get("transient_s")) for r in runs]
    return next((v for v in values if not math.isnan(v)), 0.0)


def _starts_outside(runs: Sequence[RunView]) -> str:
    """Runs whose plant is beyond a joint limit at the first tracking step, e.g. ``qp (α = 0): 25°``."""
    items = []
    for r in runs:
        if r.trace is None:
            continue
        violation = r.trace["limit_violation"][r.trace.tracking()]
        if violation.size and math.degrees(float(violation[0])) > LIMIT_TOLERANCE_DEG:
            items.append((f"{r.method} (α = {r.alpha:g})", f"{math.degrees(float(violation[0])):.1f}°"))
    if len(items) == len(runs) and len({v for _, v in items}) == 1:
        return f"every run (by {items[0][1]})"
    return ", ".join(f"{name}: {v}" for name, v in items)


def _metrics_section(data: ResultsData) -> list[Block]:
    blocks: list[Block] = [Heading(2, "Metrics")]
    extra = [c for c in data.columns if c not in _STORE_COLUMNS]
    if extra:
        blocks.append(Paragraph("Swept settings besides method and α: " + ", ".join(f"`{c}`" for c in extra) + "."))
    for experiment in data.experiments():
        runs = data.of(experiment)
        cost = _cost_of(runs)
        transient = _transient_of(runs)
        direction = COST_DIRECTION.get(cost, "see the cost's definition")
        headers = _METRIC_HEADERS + tuple(extra)
        rows = tuple(_metric_row(r) + tuple(r.row.get(c, "") for c in extra) for r in runs)
        blocks.append(Heading(3, experiment))
        outside = _starts_outside(runs)
        if outside:
            blocks.append(Paragraph(f"The plant starts tracking outside its joint range in {outside}."))
        blocks += [
            Table(
                headers,
                rows,
                f"One row per run. Errors are taken after the first {transient:g} s of tracking; lower is better "
                f"for errors, limit violation (0 = the plant stayed inside its joint ranges), saturation, failures "
                f"and times. H is the secondary cost ({cost or 'none'}): {direction}.",
            ),
        ]
    return blocks


def _claims_section(data: ResultsData) -> list[Block]:
    claims = paper_claims(data.rows)
    if claims is None:
        return []
    blocks: list[Block] = [
        Heading(2, "The paper's claims (on reconstructed parameters)"),
        Paragraph(
            "Each claim of Soto & Campa §5 is checked on the measured numbers of `results.csv`, per outer-loop "
            f"method; the verdict that answers the paper is the one for its own method, `{PAPER_METHOD}`."
        ),
    ]
    for claim in claims:
        blocks += [
            Heading(3, f"Claim {claim.number}: {claim.statement}"),
            Paragraph(f"Criterion: {claim.criterion}. **{claim.summary}**"),
            Table(
                claim.headers,
                claim.rows,
                "Measured on the MuJoCo plant on reconstructed parameters; the verdict column applies the criterion "
                "above to each method.",
            ),
        ]
    return blocks


def _comparison_section(data: ResultsData) -> list[Block]:
    blocks: list[Block] = []
    pairs = 0
    better_error = 0
    fixed_violation = 0
    violated = 0
    swept = _seeds_swept(data)
    for experiment in data.experiments():
        runs = [r for r in data.of(experiment) if r.row.get("status") == "ok"]
        seeds = {r.row.get(SEED) for r in runs}
        if swept and len(seeds) > 1:
            runs = [r for r in runs if r.row.get(SEED) == min(seeds, key=_seed_order)]
        extra = [c for c in data.columns if c not in _STORE_COLUMNS]

        def key(r: RunView, extra: list[str] = extra) -> tuple[object, ...]:  # same α and swept settings
            return (r.alpha, *(r.row.get(c, "") for c in extra))

        reference = {key(r): r for r in runs if r.method == PAPER_METHOD}
        others = [r for r in runs if r.method != PAPER_METHOD and key(r) in reference]
        if not others:
            continue
        rows = []
        for r in others:
            ref = reference[key(r)]
            e, e0 = parse_float(r.row["max_error"]), parse_float(ref.row["max_error"])
            h, h0 = parse_float(r.row["cost_final"]), parse_float(ref.row["cost_final"])
            v, v0 = parse_float(r.row["max_limit_violation"]), parse_float(ref.row["max_limit_violation"])
            s, s0 = parse_float(r.row["solve_time_median_us"]), parse_float(ref.row["solve_time_median_us"])
            ratio = e / e0 if e0 > 0 else math.nan
            rows.append(
                (
                    f"{r.alpha:g}",
                    r.method,
                    f"{_num(e, '.2e')} / {_num(e0, '.2e')}",
                    _num(ratio, ".3g"),
                    f"{_num(h, '.4g')} ({_num(h - h0, '+.3g')})",
                    f"{_num(math.degrees(v), '.3g')} / {_num(math.degrees(v0), '.3g')}",
                    f"{_num(s, '.1f')} / {_num(s0, '.1f')}",
                )
            )
            if r.method.startswith("qp"):
                pairs += 1
                better_error += int(e <= e0)
                if math.degrees(v0) > LIMIT_TOLERANCE_DEG:
                    violated += 1
                    fixed_violation += int(math.degrees(v) <= LIMIT_TOLERANCE_DEG)
        cost = _cost_of(runs)
        blocks += [
            Heading(3, experiment),
            Table(
                (
                    "α",
                    "method",
                    "max error [m]: method / pinv",
                    "error ratio",
                    "H final (− pinv)",
                    "max violation [deg]: method / pinv",
                    "solve median [µs]: method / pinv",
                ),
                tuple(rows),
                "Each method against the pseudoinverse at the same α; an error ratio below 1 and a smaller "
                f"violation are better; for H ({cost or 'none'}) {COST_DIRECTION.get(cost, '')}.",
            ),
        ]
    if not blocks:
        return []
    seeds_note = ""
    if swept:
        seeds_note = f" Where an experiment sweeps `{SEED}`, only its smallest seed is shown."
    intro = [
        Paragraph(
            "Every other outer loop against the paper's pseudoinverse, run for run (same experiment, same α); "
            "QP outer loops take the joint-position limit as a constraint when their config says so." + seeds_note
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


def _tight_section(data: ResultsData) -> list[Block]:
    blocks: list[Block] = []
    for experiment in data.experiments():
        runs = [r for r in data.of(experiment) if r.config is not None and r.config.robot.limits_deg]
        if not runs:
            continue
        limits = runs[0].config.robot.limits_deg or {}  # type: ignore[union-attr]
        joints = list(limits)
        text = ", ".join(f"{j} ∈ [{lo:g}°, {hi:g}°]" for j, (lo, hi) in limits.items())
        rows = []
        inside = []
        for r in runs:
            assert r.trace is not None
            names = list(r.trace.meta.get("joint_names", []))
            mask = r.trace.tracking()
            reach = []
            for j in joints:
                if j in names:
                    q = r.trace["q"][mask, names.index(j)]
                    reach.append(f"{math.degrees(float(q.min())):.1f}° … {math.degrees(float(q.max())):.1f}°")
            v = parse_float(r.row["max_limit_violation"])
            if math.degrees(v) <= LIMIT_TOLERANCE_DEG:
                inside.append(f"{r.method} (α = {r.alpha:g})")
            rows.append(
                (
                    r.method,
                    f"{r.alpha:g}",
                    r.row.get("status", ""),
                    "; ".join(reach),
                    _num(v, ".3g"),
                    _num(math.degrees(v), ".3g"),
                    _num(parse_float(r.row["max_error"]), ".2e"),
                    _num(parse_float(r.row["cost_final"]), ".4g"),
                    _num(100 * parse_float(r.row["saturation_fraction"]), ".1f"),
                )
            )
        blocks += [
            Heading(3, experiment),
            Paragraph(
                f"Tightened joint range: {text}. Runs that stay within {LIMIT_TOLERANCE_DEG:g}° of every range: "
                + (", ".join(inside) if inside else "none")
                + "."
            ),
            Table(
                (
                    "method",
                    "α",
                    "status",
                    f"range reached by {', '.join(joints)}",
                    "max violation [rad]",
                    "[deg]",
                    "max error [m]",
                    "H final",
                    "saturated [%]",
                ),
                tuple(rows),
                "Joint-limit violation on the plant with the tightened range; 0 is better (the plant stayed "
                "inside), as are lower errors.",
            ),
        ]
    if not blocks:
        return []
    return [Heading(2, "Tightened-limit case"), *blocks]


def _figures_section(data: ResultsData, written: list[Path]) -> list[Block]:
    blocks: list[Block] = [Heading(2, "Figures")]
    swept = _seeds_swept(data)
    if swept:
        blocks.append(
            Paragraph(
                f"Where an experiment sweeps `{SEED}`, its figures show the runs of its smallest seed only; the Monte "
                "Carlo tables cover every seed."
            )
        )
    with figures.style():
        for experiment in data.experiments():
            runs = [r for r in data.of(experiment) if r.trace is not None]
            seeds = {r.row.get(SEED) for r in runs}
            if swept and len(seeds) > 1:
                runs = [r for r in runs if r.row.get(SEED) == min(seeds, key=_seed_order)]
            if not runs:
                continue
            cost = _cost_of(runs)
            unit = str(runs[0].trace.meta.get("cost_unit", "")) if runs[0].trace is not None else ""
            transient = _transient_of(runs)
            blocks.append(Heading(3, experiment))
            items: list[tuple[str, object, str]] = [
                (
                    "error",
                    figures.error_figure(runs, transient),
                    "Task error norm against tracking time (log scale), every run; lower is better; the grey band "
                    "is the transient left out of the metrics.",
                ),
            ]
            if cost:
                items.append(
                    (
                        "cost",
                        figures.cost_figure(runs, cost, unit),
                        f"Secondary cost H(q) = {cost} against tracking time; {COST_DIRECTION.get(cost, '')}.",
                    )
                )
            items += [
                (
                    "joints",
                    figures.joints_figure(runs),
                    "Joint angles per α, outside the joint range shaded red; a curve in the red band is a limit "
                    "violation on the plant (staying out of it is better).",
                ),
                (
                    "torques",
                    figures.torques_figure(runs),
                    "Applied torques per α with the motor limits (red bands, drawn when within reach); a curve "
                    "flat at a band is saturating (less is better).",
                ),
            ]
            try:
                strobe = figures.strobe_figure(runs)
            except RedqpError:
                strobe = None
            if strobe is not None:
                items.append(
                    (
                        "strobe",
                        strobe,
                        f"The arm at {figures.STROBE_POSES} instants along its path, light to dark in time "
                        "(dashed: reference path; square: base); it shows the posture each method and α choose.",
                    )
                )
            for kind, fig, caption in items:
                rel = f"figures/{experiment}_{kind}.png"
                atomic_write(data.root / rel, figures.png_bytes(fig))  # type: ignore[arg-type]
                written.append(data.root / rel)
                blocks.append(FigureBlock(rel, f"{experiment}: {kind}", caption))
    return blocks


def _seed_order(value: str | None) -> float:
    return parse_float(value) if value not in (None, "") else math.inf


def _seeds_swept(data: ResultsData) -> bool:
    """Whether some experiment sweeps ``seed`` (its figures and pairings then use its smallest seed)."""
    return has_seed_axis(data.runs, data.columns)


def _monte_carlo_sections(data: ResultsData, written: list[Path]) -> list[Block]:
    groups = group_runs(data.runs, data.columns, _STORE_COLUMNS)
    blocks: list[Block] = []
    if has_seed_axis(data.runs, data.columns):
        seeds = len({r.row.get(SEED) for r in data.runs})
        blocks += monte_carlo_section(groups, seeds)
    return blocks + robustness_section(groups, data.notes, data.root, written)


def build_blocks(data: ResultsData, written: list[Path]) -> list[Block]:
    """The whole report; figures are written into ``data.root / "figures"`` on the way."""
    meta = data.metadata
    title = str(meta.get("comparison") or data.root.resolve().name)
    blocks: list[Block] = [Heading(1, f"redqp report: {title}")]
    if meta.get("description"):
        blocks.append(Paragraph(str(meta["description"])))
    statuses = [r.row.get("status", "") for r in data.runs]
    ok = sum(s == "ok" for s in statuses)
    blocks.append(
        Paragraph(
            f"{len(data.runs)} run{'s' * (len(data.runs) != 1)} in {len(data.experiments())} "
            f"experiment{'s' * (len(data.experiments()) != 1)}: {ok} ok, "
            f"{sum(s.startswith('diverged') for s in statuses)} diverged, "
            f"{sum(s.startswith('error') for s in statuses)} failed. Generated by `redqp report` from "
            "`results.csv`, `metadata.json` and `traces/` alone"
            + (" (and the hand-written `notes.md`)." if data.notes else ".")
        )
    )
    if any(e in PAPER_COSTS or e.startswith(tuple(PAPER_COSTS)) for e in data.experiments()):
        blocks.append(Paragraph(RECONSTRUCTED))
    blocks += _metadata_section(data)
    blocks += _metrics_section(data)
    blocks += _monte_carlo_sections(data, written)
    blocks += _claims_section(data)
    blocks += _comparison_section(data)
    blocks += _tight_section(data)
    blocks += _figures_section(data, written)
    return blocks


def render_report(root: str | Path) -> list[Path]:
    """Write ``report.md``, ``report.html`` and the figures of a results folder; return the paths.

    Figures of an earlier report that this one does not produce are removed from ``figures/``.

    Raises:
        ResultsError: The folder holds no results, or a trace is unreadable.
    """
    data = load_results(root)
    written: list[Path] = []
    blocks = build_blocks(data, written)
    title = f"redqp report: {data.metadata.get('comparison') or data.root.resolve().name}"
    md = data.root / "report.md"
    page = data.root / "report.html"
    atomic_write(md, to_markdown(blocks).encode("utf-8"))
    atomic_write(page, to_html(blocks, data.root, title).encode("utf-8"))
    keep = set(written)
    for old in sorted((data.root / "figures").glob("*.png")):
        if old not in keep:
            old.unlink()
    return [md, page, *written]
