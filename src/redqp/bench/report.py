"""The performance report: ``README.md`` and its figures from the benchmark document alone.

:func:`write_report` is a pure function of the JSON written by ``redqp bench --json`` (and, when
the folder holds one, of ``baseline.json``: an earlier ``bench.json`` of the same benchmark, put
there by hand, for a before/after table). Run ``make bench`` to regenerate both. The tables are
:mod:`.tables`, the notes on targets not met :mod:`.obstacles`, the plot :mod:`.plot`.
"""

from __future__ import annotations

import json
from pathlib import Path

from redqp.bench import tables
from redqp.bench.obstacles import obstacles
from redqp.bench.plot import batch_scaling_figure, step_time_figure
from redqp.bench.tables import Document
from redqp.report.canvas import png_bytes, style

#: The command that regenerates the report (the Makefile's ``bench`` target).
COMMAND = "redqp bench --json comparisons/performance/bench.json --report comparisons/performance"
PLOT = "step_time.png"
SCALING_PLOT = "batch_scaling.png"
BASELINE = "baseline.json"


def render(doc: Document, baseline: Document | None = None) -> str:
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
        *tables.metadata(doc),
        "",
        "## Targets",
        "",
        *tables.targets(doc, baseline),
        "",
    ]
    notes = obstacles(doc)
    if notes:
        lines += ["### What stands in the way of the targets not met", "", *notes, ""]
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
        *tables.breakdown(doc),
        "## The full step per model",
        "",
        "The full two-loop step (no trace recording) next to the bare `mj_step` of the plant, from the state "
        "the step starts in; the QP methods with the joint position limit as constraint.",
        "",
        *tables.full_steps(doc),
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
        *tables.outer(doc),
        "",
        "## The batched engine",
        "",
        "`redqp.batched.simulate_batch` runs B copies of one run (here all alike) in lockstep: the plants are "
        "one `mujoco.batch.Batch` (one thread) whose step also serves the controllers (exact model, ideal "
        "sensor), the pseudoinverse outer loop and the inner loop (11) are numpy over the batch; the QP outer "
        "loop evaluates the limits, assembles and checks the B problems together and solves DAQP's first "
        "iterate (the minimiser under the task equality) for all of them, calling DAQP per simulation only "
        "where that point leaves the box (the last column: on this trajectory the position limit does not "
        "bind). A whole batched run of the model is timed and divided by its steps and B (trace recording "
        "and tally included, as the runner step); each round also times a block of bare `mj_step` of the "
        "same plant, so the ratio is of two times measured side by side.",
        "",
        *tables.batch_scaling(doc),
        "",
        f"![cost per simulation-step against the batch size]({SCALING_PLOT})",
        "",
        "## Real-time factor of the paper comparison",
        "",
        f"Every run of `{doc['realtime']['comparison']}` built and simulated in this process, one after the "
        "other (writing traces and metrics excluded)"
        + (" — a subset under `--quick`" if doc["realtime"].get("subset") else "")
        + ":",
        "",
        *tables.realtime(doc),
        "",
    ]
    if baseline is not None:
        lines += [
            "## Before and after",
            "",
            "`baseline.json` is an earlier `bench.json` of this benchmark, put in this folder by hand (its "
            f"date: {baseline['meta'].get('date', '?')}, its commit: {baseline['meta'].get('git_commit', '?')}); "
            "`make bench` leaves it as it is.",
            "",
            *tables.before_after(doc, baseline),
            "",
        ]
    return "\n".join(lines).rstrip() + "\n"


def write_report(document: Document, folder: Path) -> list[Path]:
    """Write ``folder/README.md``, ``folder/step_time.png`` and ``folder/batch_scaling.png``; return their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    baseline_path = folder / BASELINE
    baseline = json.loads(baseline_path.read_text(encoding="utf-8")) if baseline_path.is_file() else None
    readme = folder / "README.md"
    readme.write_text(render(document, baseline), encoding="utf-8")
    plot = folder / PLOT
    with style():
        plot.write_bytes(png_bytes(step_time_figure(document)))
        scaling = folder / SCALING_PLOT
        scaling.write_bytes(png_bytes(batch_scaling_figure(document)))
    return [readme, plot, scaling]
