"""The report engine: the typed results table, plot data, sections chosen by name, optional columns."""

from __future__ import annotations

import csv
import json
import math
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from redqp.cli import main
from redqp.config.report_spec import ReportSpec
from redqp.errors import ResultsError
from redqp.report import plotdata
from redqp.report.blocks import Block, Heading, Table
from redqp.report.render import render_report
from redqp.results.columns import COLUMNS
from redqp.results.table import read_table
from redqp.results.traces import load_trace
from redqp.robots.drive import FROZEN_ACTION, frozen_record
from redqp.simulation.trace import Trace
from redqp.status import RunStatus

CONFIGS = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments"


def _write_csv(path: Path, rows: list[dict[str, str]]) -> Path:
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


def _row(**cells: str) -> dict[str, str]:
    base = {c: "0" for c in COLUMNS} | {"run": "a/pseudoinverse/alpha=0", "status": "ok", "solver": ""}
    return base | {"flags": "ok", "detail": ""} | cells


def test_table_types(tmp_path: Path) -> None:
    """Metrics are floats (empty → NaN), failures ints, status a RunStatus, flags a frozenset of them."""
    path = _write_csv(
        tmp_path / "results.csv",
        [
            _row(rms_error="1.5e-06", max_limit_violation="", solver_failures="3", flags="ok", detail="")
            | {"lyapunov_final": "0.25"},
            _row(status="limit_violated", flags="lost_tracking;limit_violated", detail="q3 left its range")
            | {"lyapunov_final": ""},
        ],
    )
    table = read_table(path)
    assert table["rms_error"].tolist() == [1.5e-06, 0.0]
    assert math.isnan(table["max_limit_violation"][0])
    assert table["solver_failures"].tolist() == [3, 0]
    assert table["status"].tolist() == [RunStatus.OK, RunStatus.LIMIT_VIOLATED]
    assert table["flags"].tolist() == [frozenset(), frozenset({RunStatus.LOST_TRACKING, RunStatus.LIMIT_VIOLATED})]
    assert table["detail"].tolist() == ["", "q3 left its range"]
    assert table["lyapunov_final"][0] == 0.25
    assert math.isnan(table["lyapunov_final"][1])


def test_table_older_status_column(tmp_path: Path) -> None:
    """A CSV without flags/detail: the reason after ``diverged:`` becomes the detail, the status the only flag."""
    row = _row(status="diverged: non-finite state at t = 1.2 s")
    newer = ("flags", "detail", "lyapunov_", "orientation_error", "max_jacobian_norm", "gain_condition_")
    older = {key: value for key, value in row.items() if not any(part in key for part in newer)}
    table = read_table(_write_csv(tmp_path / "results.csv", [older]))
    assert table["status"][0] is RunStatus.DIVERGED
    assert table["detail"][0] == "non-finite state at t = 1.2 s"
    assert table["flags"][0] == frozenset({RunStatus.DIVERGED})
    assert "lyapunov_initial" not in table.columns


def test_table_bad_cells(tmp_path: Path) -> None:
    """A status that is not a RunStatus, or a metric that is not a number, is refused with the column."""
    bad_status = _write_csv(tmp_path / "status.csv", [_row(status="fine")])
    with pytest.raises(ResultsError, match=r"^status 'fine' is not a run status; allowed: ok, lost_tracking, "):
        read_table(bad_status)
    bad_number = _write_csv(tmp_path / "number.csv", [_row(max_error="big")])
    with pytest.raises(ResultsError, match=r"number.csv: column 'max_error': 'big' is not a number$"):
        read_table(bad_number)


def test_wide_tables_are_split() -> None:
    """A table wider than 9 columns is split, its key columns repeated, every cell kept once."""
    headers = tuple(f"h{i}" for i in range(13))
    table = Table(headers, (tuple(f"c{i}" for i in range(13)),), "caption", key_columns=2)
    parts = table.parts()
    assert [p.headers for p in parts] == [headers[:9], (*headers[:2], *headers[9:])]
    assert parts[-1].caption == "Part 2 of 2. caption"
    assert {c for p in parts for c in p.rows[0][2:]} == {f"c{i}" for i in range(2, 13)}


def test_decimate_keeps_tracking_rows_and_the_difference() -> None:
    """Decimation keeps every stride-th tracking row; q_diff is ‖q − q_ref‖ at full resolution."""
    steps, n = 4001, 3
    trace = Trace.allocate(steps, n, 2, 2)
    trace.length = steps
    trace.tracking_start = 1.0
    trace.data["t"][:] = np.linspace(0.0, 4.0, steps)
    trace.data["q"][:] = np.linspace(0.0, 1.0, steps)[:, None] * np.array([1.0, 2.0, 3.0])
    reference = Trace({k: v.copy() for k, v in trace.data.items()}, steps, 1.0)
    reference.data["q"][:, 1] += 0.5
    small = plotdata.decimate(trace, reference)
    tracking = int(np.count_nonzero(trace.tracking()))
    assert tracking == 3001
    assert small.length == math.ceil(tracking / plotdata.stride(tracking))
    assert small["t"][0] == pytest.approx(1.0)
    assert small["q"].dtype == np.float16
    np.testing.assert_allclose(small["q_diff"], 0.5, rtol=1e-6)
    assert np.all(np.isnan(plotdata.decimate(trace)["q_diff"]))


def test_byte_planes_round_trip() -> None:
    """Byte planes restore every value exactly, for every stored dtype and shape."""
    rng = np.random.default_rng(1)
    for array in (rng.random((50, 3)).astype(np.float16), rng.random(7).astype(np.float32), rng.random((4, 2))):
        back = plotdata.from_byte_planes(plotdata.byte_planes(array), array.dtype, array.shape)
        assert back.dtype == array.dtype
        assert np.array_equal(back, array)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory, tiny_comparison: Callable[..., Path]) -> Path:
    """A two-run comparison (0.3 s each): pseudoinverse and qp, both α = 0, with the sections it names."""
    report = "report: {sections: [summary, status, metrics, figures]}\n"
    return tiny_comparison(tmp_path_factory.mktemp("report"), report=report)


def test_sections_named_in_the_comparison(tiny: Path) -> None:
    """Only the sections of `report.sections`, in that order; `redqp report` keeps them (plotdata/report.json)."""
    md = (tiny / "report.md").read_text()
    headings = [line for line in md.splitlines() if line.startswith("## ")]
    assert headings == ["## Run status", "## Metrics", "## Figures"]
    assert json.loads((tiny / "plotdata" / "report.json").read_text())["sections"] == [
        "summary",
        "status",
        "metrics",
        "figures",
    ]
    before = md
    assert main(["report", str(tiny)]) == 0
    assert (tiny / "report.md").read_text() == before
    assert "| `limit_violated` | a method that promises joint limits" in md


def test_difference_figure_for_coinciding_methods(tiny: Path) -> None:
    """Qp next to the pseudoinverse: the difference figure is drawn, and its data is ‖q − q_pinv‖."""
    assert (tiny / "figures" / "joint_limits_difference.png").read_bytes()[:4] == b"\x89PNG"
    stored = plotdata.load(tiny, list(csv.DictReader((tiny / "results.csv").open())))
    qp = stored.traces["joint_limits/qp"]
    full = load_trace(tiny / "traces" / "joint_limits__qp.npz")
    pinv = load_trace(tiny / "traces" / "joint_limits__pseudoinverse.npz")
    expected = np.linalg.norm(full["q"] - pinv["q"], axis=1)[:: plotdata.stride(full.length)]
    np.testing.assert_allclose(qp["q_diff"], expected.astype(np.float32), rtol=1e-6, atol=1e-12)
    assert np.all(np.isnan(stored.traces["joint_limits/pseudoinverse"]["q_diff"]))


def test_optional_columns_and_drive(tiny: Path, tmp_path: Path) -> None:
    """Lyapunov columns (with the caveat), flags, detail and drive records appear when the files carry them."""
    clone = tmp_path / "clone"
    shutil.copytree(tiny / "plotdata", clone / "plotdata")
    shutil.copy(tiny / "metadata.json", clone / "metadata.json")
    rows = list(csv.DictReader((tiny / "results.csv").open()))
    rows[1] |= {"status": "limit_violated", "flags": "limit_violated", "detail": "q3 beyond 140°"}
    rows[0] |= {"flags": "ok", "detail": ""}
    for row in rows:
        row |= {"lyapunov_initial": "2.5", "lyapunov_final": "0.125", "lyapunov_rising_fraction": "0.5"}
    _write_csv(clone / "results.csv", rows)
    summary_path = clone / "plotdata" / "runs.json"
    summaries = json.loads(summary_path.read_text())
    drive = [
        {"joint": "q1", "action": "replaced position servo", "actuator": "a1", "detail": "kp=10 kv=0",
         "lower": -150.0, "upper": 150.0, "source": "forcerange"},
        frozen_record("finger"),
    ]  # fmt: skip
    summaries["drives"].append(drive)  # each distinct list once; runs refer to it by index
    summaries["runs"]["joint_limits/qp"]["drive"] = len(summaries["drives"]) - 1
    summary_path.write_text(json.dumps(summaries))
    render_report(clone, ReportSpec(sections=["metrics", "drive"]))
    md = (clone / "report.md").read_text()
    assert "reconstructed form" in md
    assert "| V initial | V final | V rising [%] |" in md
    assert "| joint_limits/qp | limit_violated | limit_violated |" in md
    assert "`joint_limits/qp`: q3 beyond 140°" in md
    assert "| joint_limits | q1 | a1 (kp=10 kv=0) | replaced position servo | ±150 | forcerange |" in md
    assert f"| joint_limits | finger | — | {FROZEN_ACTION} | — |  |" in md
    assert "2.5 | 0.125 | 50.0 |" in md


def test_figure_kinds_named_in_the_comparison(tiny: Path, tmp_path: Path) -> None:
    """`report.figures` chooses the figures drawn; the plot data keeps only the fields they draw.

    A clone whose plot data holds fewer fields than a later `report.figures` names says which
    figures it cannot draw instead of failing.
    """
    work = tmp_path / "work"
    shutil.copytree(tiny, work)
    render_report(work, ReportSpec(figures=["joints", "error"]))
    assert sorted(p.name for p in (work / "figures").glob("*.png")) == [
        "joint_limits_error.png",
        "joint_limits_joints.png",
    ]
    md = (work / "report.md").read_text()
    assert md.index("(figures/joint_limits_joints.png)") < md.index("(figures/joint_limits_error.png)")
    stored = plotdata.load(work, list(csv.DictReader((work / "results.csv").open())))
    assert {name: sorted(trace.data) for name, trace in stored.traces.items()} == {
        "joint_limits/pseudoinverse": ["error_norm", "q", "t"],
        "joint_limits/qp": ["error_norm", "q", "t"],
    }
    assert "drive" not in stored.traces["joint_limits/qp"].meta  # the summaries hold the drive records
    clone = tmp_path / "clone"
    shutil.copytree(work, clone, ignore=shutil.ignore_patterns("traces"))
    render_report(clone, ReportSpec(figures=["error", "torques"]))
    md = (clone / "report.md").read_text()
    assert (
        "The plot data (`plotdata/`) was written for other figures; not drawn: `joint_limits: torques` "
        "(run `redqp report` where the traces are to rewrite it)." in md
    )
    assert "(figures/joint_limits_error.png)" in md
    assert not (clone / "figures" / "joint_limits_torques.png").exists()


def test_drive_records_are_stored_once_per_distinct_list(tiny: Path) -> None:
    """runs.json holds each distinct drive list once; every run refers to it and loads it back whole."""
    stored = json.loads((tiny / "plotdata" / "runs.json").read_text())
    assert len(stored["drives"]) == len({json.dumps(d) for d in stored["drives"]})
    assert {run["drive"] for run in stored["runs"].values()} == set(range(len(stored["drives"])))


def test_refresh_reads_each_trace_once(tiny: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The pseudoinverse's trace serves its own row and the qp's difference: two runs, two reads, the same bytes."""
    work = tmp_path / "work"
    shutil.copytree(tiny, work)
    before = {p.name: p.read_bytes() for p in sorted((work / "plotdata").iterdir())}
    read: list[str] = []

    def counted(path: Path) -> Trace:
        read.append(Path(path).name)
        return load_trace(path)

    monkeypatch.setattr(plotdata, "load_trace", counted)
    render_report(work)
    assert sorted(read) == ["joint_limits__pseudoinverse.npz", "joint_limits__qp.npz"]
    assert {p.name: p.read_bytes() for p in sorted((work / "plotdata").iterdir())} == before


def test_experiments_without_ranges_show_no_violation_and_batched_timing_is_named(tmp_path: Path) -> None:
    """The paper comparison as `make demo` writes it: no violation column where the arm has no ranges, a note on timing.

    The committed rows with the potential-energy and manipulability violations made NaN, as the
    arm without ranges records them; the joint-limit experiments keep their column; every table
    holding batched rows says their solve and wall times are batch-level.
    """
    from redqp.report.data import BATCH_TIMING, load_results
    from redqp.report.pairs import comparison_section
    from redqp.report.sections import metrics_section

    source = Path(__file__).resolve().parents[1] / "comparisons" / "paper"
    rows = list(csv.DictReader((source / "results.csv").open(encoding="utf-8")))
    for row in rows:
        if row["experiment"] in ("potential_energy", "manipulability"):
            row["max_limit_violation"] = "nan"
    _write_csv(tmp_path / "results.csv", rows)
    shutil.copy(source / "metadata.json", tmp_path / "metadata.json")
    data = load_results(tmp_path, plots=False)

    def tables(blocks: list[Block]) -> dict[str, list[Table]]:
        out: dict[str, list[Table]] = {}
        heading = ""
        for block in blocks:
            if isinstance(block, Heading):
                heading = block.text
            if isinstance(block, Table):
                out.setdefault(heading, []).append(block)
        return out

    for section, column in ((metrics_section, "max limit violation [deg]"), (comparison_section, "max violation")):
        by_experiment = tables(section(data))
        for experiment, shown in by_experiment.items():
            headers = [h for table in shown for part in table.parts() for h in part.headers]
            ranged = experiment.startswith("joint_limits")
            assert any(h.startswith(column) for h in headers) is ranged, (section.__name__, experiment)
            assert all(BATCH_TIMING in table.caption for table in shown)
        assert set(by_experiment) == {"joint_limits", "potential_energy", "manipulability", "joint_limits_tight"}
