"""End to end: `redqp run` on a tiny comparison, the report, resume, --rerun, the lock, failures."""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

import redqp.execution.execute as execute
import redqp.execution.tasks as tasks
from redqp.cli import main
from redqp.compose.build import RunSetup
from redqp.config.plan import PlannedRun
from redqp.config.schema import RunConfig
from redqp.results.columns import COLUMNS
from redqp.results.store import ResultsStore
from redqp.simulation.trace import Trace

CONFIGS = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments"
REQUIRED = [
    *("run", "experiment", "method", "solver", "alpha", "status", "rms_error", "max_error", "final_error"),
    *("cost_initial", "cost_final", "max_limit_violation", "saturation_fraction", "solver_failures"),
    *("solve_time_median_us", "wall_s"),
]


def _tiny(tmp_path: Path, alphas: str = "[0, -20]") -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(
        "name: tiny\n"
        "experiments:\n"
        "  joint_limits:\n"
        f"    config: {CONFIGS / 'paper_joint_limits.yaml'}\n"
        "    set: {duration: 0.3, transient: 0.1}\n"
        f"    grid: {{outer.alpha: {alphas}}}\n"
        "grid:\n"
        "  plant.friction.viscous: [0.0]\n"
    )
    return path


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "results.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


def _digests(out: Path) -> dict[str, str]:
    files = [out / "report.md", out / "report.html", *sorted((out / "figures").glob("*.png"))]
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in files}


def _mtimes(out: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in sorted((out / "traces").glob("*.npz"))}


@pytest.fixture(scope="module")
def done(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A tiny comparison (2 runs, 0.3 s each) run once with two worker processes."""
    tmp = tmp_path_factory.mktemp("tiny")
    config = _tiny(tmp)
    out = tmp / "out"
    assert main(["run", str(config), "--out", str(out), "--jobs", "2"]) == 0
    return config, out


def test_results_csv(done: tuple[Path, Path]) -> None:
    """One row per run with every documented column, the swept key, and a trace per run."""
    _, out = done
    rows = _rows(out)
    assert [r["run"] for r in rows] == [
        "joint_limits/viscous=0/alpha=0",
        "joint_limits/viscous=0/alpha=-20",
    ]
    header = next(csv.reader((out / "results.csv").open()))
    assert header == [*COLUMNS, "plant.friction.viscous"]
    assert set(REQUIRED) <= set(header)
    for row in rows:
        assert row["status"] == "ok"
        assert row["method"] == "pseudoinverse"
        assert row["solver"] == ""
        assert float(row["max_error"]) < 1e-3
        assert float(row["max_limit_violation"]) == 0.0
        assert (out / row["trace"]).is_file()
    assert float(rows[1]["cost_final"]) < float(rows[0]["cost_final"])  # α = −20 lowers H
    assert (out / "metadata.json").is_file()
    assert not list(out.rglob("*.tmp"))
    assert not (out / ".redqp.lock").exists()


def test_metadata_records_the_execution(done: tuple[Path, Path]) -> None:
    """metadata.json says how many runs ran, their control steps, the workers and the wall time (>= each run's)."""
    _, out = done
    record = json.loads((out / "metadata.json").read_text())["execution"]
    assert {k: record[k] for k in ("runs", "control_steps", "jobs", "executor")} == {
        "runs": 2,
        "control_steps": 600,  # 2 runs of 0.3 s at 1 ms, no approach
        "jobs": 2,
        "executor": "local",
    }
    assert record["wall_s"] >= max(float(r["wall_s"]) for r in _rows(out)) > 0


def test_report_contents(done: tuple[Path, Path]) -> None:
    """The report opens with the metadata table and has the metrics and all five figures, linked from the HTML."""
    _, out = done
    md = (out / "report.md").read_text()
    assert md.index("## Metadata") < md.index("## Metrics")
    for item in ("redqp version", "git commit", "date of the runs", "CPU", "mujoco", "qpsolvers"):
        assert f"| {item}" in md
    assert "The paper's claims (on reconstructed parameters)" in md
    kinds = ("error", "cost", "joints", "torques", "strobe")
    assert sorted(p.name for p in (out / "figures").glob("*.png")) == sorted(f"joint_limits_{k}.png" for k in kinds)
    page = (out / "report.html").read_text()
    assert page.count('<img src="figures/joint_limits_') == 5
    assert "data:image" not in page
    for kind in kinds:
        assert (out / "figures" / f"joint_limits_{kind}.png").read_bytes()[:4] == b"\x89PNG"


def test_report_regenerates_identically(done: tuple[Path, Path], tmp_path: Path) -> None:
    """`redqp report` from results.csv, metadata.json and traces alone writes the bytes the run wrote."""
    _, out = done
    before = _digests(out)
    assert main(["report", str(out)]) == 0
    assert _digests(out) == before
    copy = tmp_path / "elsewhere"
    shutil.copytree(out / "traces", copy / "traces")
    for name in ("results.csv", "metadata.json"):
        shutil.copy(out / name, copy / name)
    assert main(["report", str(copy)]) == 0
    assert _digests(copy) == before


def test_report_from_plotdata_without_traces(done: tuple[Path, Path], tmp_path: Path) -> None:
    """A clone holds results.csv, metadata.json and plotdata/ only: it redraws the same report, byte for byte."""
    _, out = done
    before = _digests(out)
    plots = sorted((out / "plotdata").iterdir())
    assert [p.name for p in plots] == sorted(
        ["joint_limits__viscous=0__alpha=0.npz", "joint_limits__viscous=0__alpha=-20.npz", "runs.json", "report.json"]
    )
    assert sum(p.stat().st_size for p in plots) < 100_000
    clone = tmp_path / "clone"
    shutil.copytree(out / "plotdata", clone / "plotdata")
    for name in ("results.csv", "metadata.json"):
        shutil.copy(out / name, clone / name)
    assert main(["report", str(clone)]) == 0
    assert _digests(clone) == before
    assert {p.name: p.read_bytes() for p in sorted((clone / "plotdata").iterdir())} == {
        p.name: p.read_bytes() for p in plots
    }


def test_report_keeps_figures_it_cannot_redraw(done: tuple[Path, Path], tmp_path: Path) -> None:
    """Without traces and without plot data the figures on disk stay, and the report says why none is drawn."""
    _, out = done
    bare = tmp_path / "bare"
    shutil.copytree(out / "figures", bare / "figures")
    for name in ("results.csv", "metadata.json"):
        shutil.copy(out / name, bare / name)
    assert main(["report", str(bare)]) == 0
    assert sorted(p.name for p in (bare / "figures").iterdir()) == sorted(p.name for p in (out / "figures").iterdir())
    md = (bare / "report.md").read_text()
    assert "No plot data (`plotdata/`) and no traces for: `joint_limits`" in md
    assert "![" not in md


def test_resume_skips_complete_runs(done: tuple[Path, Path], capsys: pytest.CaptureFixture[str]) -> None:
    """A second run recomputes nothing; --rerun recomputes everything; the report stays the same file set."""
    config, out = done
    before = _mtimes(out)
    capsys.readouterr()
    assert main(["run", str(config), "--out", str(out), "--no-report"]) == 0
    assert "0 ran, 2 already complete" in capsys.readouterr().out
    assert _mtimes(out) == before
    assert main(["run", str(config), "--out", str(out), "--rerun", "--only", "joint_limits/*/alpha=0"]) == 0
    assert "1 ran, 0 already complete" in capsys.readouterr().out
    after = _mtimes(out)
    assert after["joint_limits__viscous=0__alpha=0.npz"] != before["joint_limits__viscous=0__alpha=0.npz"]
    assert after["joint_limits__viscous=0__alpha=-20.npz"] == before["joint_limits__viscous=0__alpha=-20.npz"]
    assert len(_rows(out)) == 2


def test_changed_config_recomputes_only_changed_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A run whose config changed is recomputed; a run no longer in the config leaves results.csv."""
    out = tmp_path / "out"
    assert main(["run", str(_tiny(tmp_path, "[0]")), "--out", str(out), "--no-report"]) == 0
    before = _mtimes(out)
    capsys.readouterr()
    assert main(["run", str(_tiny(tmp_path, "[0, -5]")), "--out", str(out), "--no-report"]) == 0
    assert "1 ran, 1 already complete" in capsys.readouterr().out
    assert _mtimes(out)["joint_limits__viscous=0__alpha=0.npz"] == before["joint_limits__viscous=0__alpha=0.npz"]
    assert main(["run", str(_tiny(tmp_path, "[-5]")), "--out", str(out), "--no-report"]) == 0
    assert [r["run"] for r in _rows(out)] == ["joint_limits/viscous=0/alpha=-5"]


def test_second_writer_is_refused(done: tuple[Path, Path], capsys: pytest.CaptureFixture[str]) -> None:
    """While one process holds the output folder, another `redqp run` into it exits 2 with a clear message."""
    config, out = done
    store = ResultsStore(out)
    with store.lock():
        code = main(["run", str(config), "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 2
        assert err == (
            f"error: {out}: another redqp process (pid {os.getpid()}) is writing into this folder; "
            f"wait for it to finish or choose another --out (lock file {out / '.redqp.lock'})\n"
        )
        assert main(["report", str(out)]) == 2
    assert not (out / ".redqp.lock").exists()


def test_failed_run_is_a_row(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """An exception inside one run becomes an `error` row with the message, the others run, and the exit code is 3.

    (A failing run leaves its batch the same way: see tests/test_batch.py.)
    """
    import redqp.compose.build as build_module

    real = build_module.build

    def flaky(config: RunConfig, base_dir: Path | None = None) -> RunSetup:
        if config.outer.alpha == 0.0:
            raise RuntimeError("boom")
        return real(config, base_dir)

    monkeypatch.setattr(build_module, "build", flaky)
    out = tmp_path / "out"
    assert main(["run", str(_tiny(tmp_path)), "--out", str(out), "--no-report"]) == 3
    rows = {r["run"]: r for r in _rows(out)}
    failed = rows["joint_limits/viscous=0/alpha=0"]
    assert (failed["status"], failed["flags"], failed["detail"]) == ("error", "error", "RuntimeError: boom")
    assert rows["joint_limits/viscous=0/alpha=0"]["trace"] == ""
    assert rows["joint_limits/viscous=0/alpha=-20"]["status"] == "ok"
    captured = capsys.readouterr()
    assert "2 runs: 2 ran, 0 already complete; ok 1, error 1; results in" in captured.out
    assert "  error: joint_limits/viscous=0/alpha=0: RuntimeError: boom\n" in captured.err
    monkeypatch.setattr(build_module, "build", real)
    assert main(["run", str(_tiny(tmp_path)), "--out", str(out), "--no-report"]) == 0  # the failed run is retried
    assert all(r["status"] == "ok" for r in _rows(out))


def test_interrupt_keeps_finished_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """SIGTERM after the first run: exit 143, its row and trace kept, nothing torn, the rest resumes (one by one)."""
    real = tasks.execute_run
    calls: list[str] = []

    def interrupted_after_one(run: PlannedRun, trace_path: Path, trace_ref: str, *progress: Any) -> dict[str, Any]:
        if calls:
            raise execute.Interrupted(signal.SIGTERM)
        calls.append(run.name)
        return real(run, trace_path, trace_ref, *progress)

    for module in (execute, tasks):  # a run with progress, and a task's runs
        monkeypatch.setattr(module, "execute_run", interrupted_after_one)
    out = tmp_path / "out"
    assert main(["run", str(_tiny(tmp_path)), "--out", str(out), "--engine", "serial"]) == 143
    assert [r["run"] for r in _rows(out)] == calls
    assert not list(out.rglob("*.tmp"))
    assert not (out / ".redqp.lock").exists()
    assert not (out / "report.md").exists()
    for module in (execute, tasks):
        monkeypatch.setattr(module, "execute_run", real)
    capsys.readouterr()
    assert main(["run", str(_tiny(tmp_path)), "--out", str(out), "--no-report"]) == 0
    assert "1 ran, 1 already complete" in capsys.readouterr().out


def test_single_run_config(tmp_path: Path) -> None:
    """A plain run config file is a comparison of one run named after it."""
    config = tmp_path / "one.yaml"
    text = (CONFIGS / "paper_manipulability.yaml").read_text()
    config.write_text(text.replace("\nduration: 20.0", "\nduration: 0.2") + "transient: 0.05\n")
    out = tmp_path / "out"
    assert main(["run", str(config), "--out", str(out), "--no-report"]) == 0
    assert [r["run"] for r in _rows(out)] == ["manipulability"]


def test_validate_and_list(capsys: pytest.CaptureFixture[str]) -> None:
    """`redqp validate --strict` accepts the paper comparison, no warning, and lists its runs; `redqp list` the choices.

    The manipulability experiment starts at q2 = 175°, outside the reconstructed [−150°, 150°] of
    cost (4); it runs the arm without ranges, so nothing is outside.
    """
    paper = Path(__file__).resolve().parents[1] / "comparisons" / "paper" / "comparison.yaml"
    assert main(["validate", "--strict", str(paper)]) == 0
    captured = capsys.readouterr()
    out = captured.out
    assert captured.err == ""
    assert "ok, 36 runs" in out
    assert "joint_limits_tight/qp/alpha=-20" in out
    assert main(["list", "--defaults"]) == 0
    assert "| `outer.alpha` |" in capsys.readouterr().out


def test_python_m_redqp_list() -> None:
    """`python -m redqp list` is the same program."""
    done = subprocess.run([sys.executable, "-m", "redqp", "list"], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    lines = dict(line.split(": ", 1) for line in done.stdout.strip().splitlines())
    assert set(lines) == {"robots", "methods", "costs", "solvers"}
    assert "paper_arm" in lines["robots"]
    assert lines["methods"].startswith("pseudoinverse, damped_pseudoinverse, qp")
    assert "joint_limits" in lines["costs"]


#: The paper's circle moved so that its far side (0.98 m from joint 1) is out of the arm's 0.94 m reach.
FAR_CIRCLE = "trajectory: {type: circle, center: [0.5, 0.25], radius: 0.45, period: 10.0, start_angle_deg: 180.0}\n"


def _far(tmp_path: Path) -> Path:
    """The joint-limit run config with a circle that leaves the workspace half-way (5 s at 1 ms)."""
    data = yaml.safe_load((CONFIGS / "paper_joint_limits.yaml").read_text())
    data.update(name="far", duration=5.0, trajectory=yaml.safe_load(FAR_CIRCLE)["trajectory"])
    path = tmp_path / "far.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_path_leaving_the_workspace_is_not_ok(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The far circle: a workspace warning, the run lost_tracking with its error in words, exit 3; 0 when allowed."""
    config, out = _far(tmp_path), tmp_path / "out"
    assert main(["run", str(config), "--out", str(out), "--no-report"]) == 3
    captured = capsys.readouterr()
    [row] = _rows(out)
    assert (row["status"], row["flags"]) == ("lost_tracking", "lost_tracking")
    assert row["detail"].startswith("max error ")
    assert row["detail"].endswith(" mm > tolerance 1 mm")
    assert float(row["max_error"]) > 0.01
    assert f"1 run: 1 ran, 0 already complete; lost_tracking 1; results in {out / 'results.csv'}" in captured.out
    assert f"  lost_tracking: far: {row['detail']}\n" in captured.err
    assert captured.err.startswith(f"warning: {config}: trajectory: the reference leaves the reachable workspace: ")
    assert main(["run", str(config), "--out", str(out), "--no-report", "--allow-failures"]) == 0
    assert "0 ran, 1 already complete; lost_tracking 1;" in capsys.readouterr().out
    assert main(["run", str(config), "--out", str(tmp_path / "strict"), "--strict"]) == 2
    assert capsys.readouterr().err.startswith(f"error: {config}: trajectory: the reference leaves the reachable")


def test_out_that_is_a_file_or_read_only_is_one_line(tmp_path: Path) -> None:
    """`--out` naming an existing file, or a folder that cannot be written: exit 2 and one `error:` line."""
    config = tmp_path / "one.yaml"
    text = (CONFIGS / "paper_manipulability.yaml").read_text()
    config.write_text(text.replace("\nduration: 20.0", "\nduration: 0.2") + "transient: 0.05\n")
    a_file = tmp_path / "results.txt"
    a_file.write_text("")
    if os.geteuid() == 0:  # root writes through permissions: use a read-only file system instead
        read_only = Path("/sys/redqp-out")
    else:
        read_only = tmp_path / "ro"
        read_only.mkdir(mode=0o555)
    for out, message in [
        (a_file, f"error: {a_file}: exists and is not a folder; allowed: a new or existing results folder\n"),
        (read_only, f"error: {read_only}: cannot write into this folder ("),
    ]:
        done = subprocess.run(
            [sys.executable, "-m", "redqp", "run", str(config), "--out", str(out)],
            capture_output=True,
            text=True,
            check=False,
        )
        assert done.returncode == 2
        lines = [line for line in done.stderr.splitlines() if not line.startswith("warning: ")]
        assert len(lines) == 1
        assert (lines[0] + "\n").startswith(message)
        assert lines[0].endswith("; choose a writable --out") or out == a_file


def test_validate_takes_many_files_and_strict_refuses(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`validate paper_*.yaml`: every file, its runs and estimates; no warning, --strict accepts; a bad start: 2."""
    files = sorted(str(p) for p in CONFIGS.glob("paper_*.yaml"))
    assert main(["validate", *files]) == 0
    captured = capsys.readouterr()
    assert [line.split(":")[0] for line in captured.out.splitlines() if not line.startswith(" ")] == files
    steps = 20_000  # 20 s at 1 ms
    assert f"  joint_limits  (~{steps * 50e-6:.3g} s, trace {steps * Trace.row_bytes(3, 2, 2) / 1e6:.3g} MB)\n" in (
        captured.out
    )
    assert captured.err == ""
    assert main(["validate", "--strict", *files]) == 0
    capsys.readouterr()
    ranged = tmp_path / "ranged.yaml"  # the manipulability experiment on the arm with cost (4)'s ranges
    ranged.write_text(
        (CONFIGS / "paper_manipulability.yaml").read_text().replace("ranges: none", "ranges: reconstructed")
    )
    assert main(["validate", "--strict", str(ranged), *files]) == 2
    refused = capsys.readouterr()
    warning = f"{ranged}: initial.q_deg: joint 'q2' starts at 175 deg, outside its range [-150, 150] deg"
    assert refused.err == f"error: {warning}\n1 of 4 files failed\n"
    # the files after the refused one are still checked
    assert [line.split(":")[0] for line in refused.out.splitlines() if not line.startswith(" ")] == files


def test_help_lists_the_exit_codes(capsys: pytest.CaptureFixture[str]) -> None:
    """`redqp --help` ends with every exit code and its meaning."""
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    for code in ("0", "1", "2", "3", "130/143"):
        assert f"\n  {code:<8} " in text.split("exit codes:")[1]


def test_help_of_each_command_is_its_handler_docstring(capsys: pytest.CaptureFixture[str]) -> None:
    """`redqp --help` lists each command with its docstring's first line; `redqp NAME --help` adds the rest."""
    assert main(["--help"]) == 0
    listing = capsys.readouterr().out
    assert "    validate  check a config without running it\n" in listing
    assert "    report    regenerate the report of a results folder\n" in listing
    assert main(["report", "--help"]) == 0
    assert (
        "Rewrite DIR/report.md, DIR/report.html and DIR/figures/ from DIR/results.csv, DIR/metadata.json and "
        "DIR/traces/ alone (identical bytes for identical results)."
    ) in " ".join(capsys.readouterr().out.split())
