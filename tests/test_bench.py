"""`redqp bench --quick` writes a well-formed JSON and report; the report's look-ups and notes.

Nothing here checks a timing: the benchmark's numbers live in comparisons/performance/.
"""

import json
import math
from pathlib import Path

import qpsolvers

from redqp.bench.obstacles import obstacles
from redqp.bench.rows import TARGETS, Rows
from redqp.bench.suite import options, unjudged
from redqp.bench.tables import per_method
from redqp.bench.timing import Stats
from redqp.cli import main
from redqp.registry import PERSISTENT_BACKENDS
from redqp.simulation.loop import STAGES

RATIO_KEYS = (
    "full_step_over_mj_step_3dof",
    "qp_over_pinv_outer",
    "mink_over_redqp_outer",
    "osqp_over_daqp_outer",
    "proxsuite_over_daqp_outer",
    "full_step_over_mj_step_n30",
    "realtime_factor_paper",
    "batched_pinv_step_over_mj_step",
    "batched_qp_step_over_mj_step",
    "batched_qp_binding_step_over_mj_step",
    "batched_collision_step_over_mj_step",
    "batched_over_serial_pinv",
)
PERSISTENT = [b for b in PERSISTENT_BACKENDS if b in qpsolvers.available_solvers]


# -- the benchmark's command line -------------------------------------------------------------------


def test_bench_quick_writes_the_documented_json_and_report(tmp_path, capsys):
    """`redqp bench --quick --json F --report D`: every ratio finite and positive, rows well formed."""
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--json", str(out), "--report", str(tmp_path / "report")]) == 0
    doc = json.loads(out.read_text())
    assert set(RATIO_KEYS) <= set(doc["ratios"])
    for key in RATIO_KEYS:
        value = doc["ratios"][key]
        assert isinstance(value, float)
        assert math.isfinite(value)
        assert value > 0, key
    assert [t["name"] for t in doc["targets"]] == list(RATIO_KEYS)
    # the binding case binds: q1 on its bound from 0.7 s of 2 s, DAQP solving those steps
    assert 0.6 < doc["ratios"]["batched_qp_binding_backend_share"] < 0.7
    for target in doc["targets"]:
        assert isinstance(target["met"], bool)
        assert target["value"] == doc["ratios"][target["name"]]
    kinds = {row["kind"] for row in doc["results"]}
    assert {"mj_step", "outer", "inner", "full_step", "runner_step", "mink_solve_ik", "mink_problem"} <= kinds
    for row in doc["results"]:
        assert {"model", "n", "kind", "method", "backend", "median_us", "p99_us", "mean_us", "samples"} <= set(row)
        assert math.isfinite(row["median_us"])
        assert row["median_us"] > 0
        assert row["p99_us"] >= row["median_us"]
        assert row["samples"] > 0
    methods = {(r["method"], r["backend"]) for r in doc["results"] if r["kind"] == "outer"}
    for method in ("qp", "qp_soft", "qp_slack", "qp_hierarchy"):
        assert {(method, b) for b in PERSISTENT} <= methods
    assert {("pseudoinverse", None), ("damped_pseudoinverse", None)} <= methods
    for method in ("pseudoinverse", "qp"):  # the control loop's own stages, in the order of a period
        rows = [r for r in doc["results"] if (r["kind"], r["model"], r["method"]) == ("stage", "paper_arm", method)]
        stages = [r["stage"] for r in rows]
        assert tuple(stages) == STAGES, method
    assert doc["realtime"]["simulated_s"] > 0
    assert doc["realtime"]["wall_s"] > 0
    assert (tmp_path / "report" / "README.md").read_text().startswith("# Performance")
    assert (tmp_path / "report" / "step_time.png").read_bytes()[:4] == b"\x89PNG"
    printed = capsys.readouterr().out
    assert "full_step_over_mj_step_3dof" in printed
    assert printed.startswith("--quick: indicative numbers (8 rounds of 20 calls, models paper_arm, planar_30)")
    lines = {line.split()[0]: line for line in printed.splitlines()[1:]}
    for name in ("realtime_factor_paper", "batched_pinv_step_over_mj_step", "batched_over_serial_pinv"):
        assert ": not judged: " in lines[name], name
    assert "target is at B = 256" in lines["batched_qp_step_over_mj_step"]
    assert "not judged" not in lines["full_step_over_mj_step_3dof"]


def test_the_full_benchmark_judges_every_target():
    """Only --quick leaves targets unjudged: the full benchmark runs at the conditions they are set on."""
    assert unjudged(options()) == {}
    assert set(unjudged(options(quick=True))) == {
        "realtime_factor_paper",
        "batched_pinv_step_over_mj_step",
        "batched_qp_step_over_mj_step",
        "batched_over_serial_pinv",
    }


def test_bench_without_the_paper_comparison_is_a_usage_error(tmp_path, capsys):
    """A missing comparison file is bad input (exit code 2) with a message naming it."""
    assert main(["bench", "--quick", "--comparison", str(tmp_path / "none.yaml")]) == 2
    assert "none.yaml: no such comparison file" in capsys.readouterr().err


# -- the report's look-ups and notes ----------------------------------------------------------------


def _stats(median_us: float) -> Stats:
    return Stats(median_us, 2 * median_us, median_us, 10)


def _rows() -> Rows:
    rows = Rows()
    for label, median in (("pseudoinverse", 3.0), ("qp/osqp", 8.0), ("qp/daqp", 2.0)):
        rows.add("paper_arm", 3, "outer", label, _stats(median))
    for stage, median in (("measure", 1.0), ("outer", 5.0)):
        rows.add("paper_arm", 3, "stage", "qp/daqp", _stats(median), stage=stage)
    rows.add("planar_30", 30, "outer", "qp/osqp", _stats(9.0))
    return rows


def test_rows_are_found_by_label_and_stage():
    """Rows.get matches method/backend and the stage; labels keep the measured order; the fastest QP backend wins."""
    rows = _rows()
    assert rows.get("paper_arm", "outer", "qp/daqp")["median_us"] == 2.0
    assert rows.get("paper_arm", "outer", "qp") is None
    assert rows.get("paper_arm", "stage", "qp/daqp") is None  # a stage row needs its stage
    assert rows.median("paper_arm", "stage", "qp/daqp", "outer") == 5.0
    assert math.isnan(rows.median("planar_30", "outer", "qp/daqp"))
    assert rows.labels("outer") == ["pseudoinverse", "qp/osqp", "qp/daqp"]
    assert rows.labels("outer", "planar_30") == ["qp/osqp"]
    assert rows.fastest_qp("paper_arm", "outer") == "qp/daqp"
    assert rows.fastest_qp("paper_arm", "full_step") == ""


def test_obstacles_explain_each_target_not_met_and_only_those():
    """A target not met gets one bullet with the measured medians; a met one none."""
    ratios = {t.name: 1.0 for t in TARGETS} | {"osqp_over_daqp_outer": 4.0}
    doc = {
        "results": _rows().rows,
        "ratios": ratios,
        "targets": [{"name": t.name, "met": t.name != "osqp_over_daqp_outer"} for t in TARGETS],
    }
    assert obstacles(doc) == [
        "- **`osqp_over_daqp_outer` = 4.00**: the osqp backend's own iterations dominate "
        "(8.0 µs against 2.0 µs for daqp)."
    ]
    doc["targets"] = [{"name": t.name, "met": True} for t in TARGETS]
    assert obstacles(doc) == []


def test_real_time_runs_are_summed_per_method():
    """Simulated and wall seconds add up per method, in the order first run."""
    realtime = {
        "per_run": [
            {"method": "qp", "simulated_s": 10.0, "wall_s": 0.5},
            {"method": "pseudoinverse", "simulated_s": 10.0, "wall_s": 0.2},
            {"method": "qp", "simulated_s": 20.0, "wall_s": 1.5},
        ]
    }
    assert per_method(realtime) == {"qp": (30.0, 2.0, 2), "pseudoinverse": (10.0, 0.2, 1)}


def test_a_baseline_in_the_folder_gives_a_before_after_table() -> None:
    """An earlier bench.json put in the folder as baseline.json is compared target by target."""
    from redqp.bench.report import render

    doc = json.loads((Path(__file__).resolve().parents[1] / "comparisons" / "performance" / "bench.json").read_text())
    text = render(doc, baseline=doc)
    assert "## Before and after" in text
    assert "an earlier `bench.json` of this benchmark" in text
    assert "## Before and after" not in render(doc)


def test_the_benchmark_builds_every_registered_method_as_a_config_would() -> None:
    """The outer loops come from the composition root's factories: one per method, per backend where it takes one."""
    from redqp.bench.cases import LIMIT_GAIN, outer_cases
    from redqp.resolvers.methods import CLOSED_FORM, QP_METHODS
    from redqp.robots import paper_arm

    cases, _ = outer_cases(paper_arm(), ["daqp", "quadprog"], (*CLOSED_FORM, *QP_METHODS))
    expected = {"pseudoinverse": "PseudoinverseResolver", "damped_pseudoinverse": "DampedPseudoinverseResolver"}
    expected |= {f"{m}/{b}": "QPResolver" for m in QP_METHODS for b in ("daqp", "quadprog")}
    assert {c.label: type(c.resolver).__name__ for c in cases} == expected
    for case in cases:
        assert case.resolver.method == case.method
        if case.backend is not None:  # the QPs: the benchmark's constraint, on the case's backend
            assert case.resolver.solver.name == case.backend
            (limit,) = case.resolver.limits
            assert (type(limit).__name__, limit.gain) == ("PositionLimit", LIMIT_GAIN)
