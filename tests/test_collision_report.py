"""The collisions section of the report: the minimum-distance table and the distance figure."""

from __future__ import annotations

import csv
import hashlib
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from matplotlib.figure import Figure

from collision_scenes import scene_run
from redqp.cli import main
from redqp.report.collisions import safety_distances
from redqp.report.figures import legend_outside

PAPER = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments" / "paper_joint_limits.yaml"
#: A thin post the tool reaches after about 0.5 s of the paper's circle.
POST = {"name": "post", "type": "cylinder", "fromto": [0.39, 0.30, -0.1, 0.39, 0.30, 0.1], "radius": 0.01}


@pytest.fixture(scope="module")
def done(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("collisions")
    comparison = {
        "name": "collisions",
        "base": {"duration": 1.0, "transient": 0.5},
        "experiments": {
            "post": {"config": str(PAPER), "set": {"scene": {"obstacles": [POST]}}},
            "free": {"config": str(PAPER)},
        },
        "grid": {"outer.method": ["pseudoinverse"], "outer.alpha": [0, -20]},
    }
    (root / "comparison.yaml").write_text(yaml.safe_dump(comparison))
    out = root / "out"
    assert main(["run", str(root / "comparison.yaml"), "--out", str(out), "--jobs", "1", "--allow-failures"]) == 0
    return out


def _digests(folder: Path) -> dict[str, str]:
    files = [folder / "report.md", folder / "report.html", *sorted((folder / "figures").glob("*.png"))]
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in files}


def test_the_section_lists_the_audited_runs_only(done: Path) -> None:
    md = (done / "report.md").read_text()
    section = md[md.index("## Collisions") : md.index("## Figures")]
    assert "### post" in section
    assert "### free" not in section
    rows = [line for line in section.splitlines() if line.startswith("| pseudoinverse")]
    assert len(rows) == 2
    results = {(r["experiment"], float(r["alpha"])): r for r in csv.DictReader((done / "results.csv").open())}
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        result = results["post", float(cells[1])]
        assert float(cells[2]) < 0  # min distance [mm]: the tool went into the post
        assert float(cells[3]) == pytest.approx(float(result["influence_time"]), rel=5e-3)  # time within d_i [s]
        assert float(cells[3]) > float(cells[4]) > 0  # inside d_i before and while in contact [s]
        # what avoiding costs, from the run's results row: max error [mm], fallbacks, outer step [µs]
        assert float(cells[5]) == pytest.approx(1e3 * float(result["max_error"]), rel=5e-3)
        assert cells[6] == result["solver_failures"] == "0"
        assert float(cells[7]) == pytest.approx(float(result["solve_time_median_us"]), rel=5e-3)
        assert cells[8] == "collided"
    assert (done / "figures" / "post_distance.png").read_bytes()[:4] == b"\x89PNG"
    assert not (done / "figures" / "free_distance.png").exists()


def test_the_plot_data_keeps_the_distance_of_audited_runs_and_redraws_the_same(done: Path, tmp_path: Path) -> None:
    with np.load(done / "plotdata" / "post__alpha=0__pseudoinverse.npz") as npz:
        assert "min_distance" in npz.files
    with np.load(done / "plotdata" / "free__alpha=0__pseudoinverse.npz") as npz:
        assert not any(name.startswith("min_distance") for name in npz.files)
    before = _digests(done)
    clone = tmp_path / "clone"
    shutil.copytree(done / "plotdata", clone / "plotdata")
    for name in ("results.csv", "metadata.json"):
        shutil.copy(done / name, clone / name)
    assert main(["report", str(clone)]) == 0
    assert _digests(clone) == before


def test_the_notes_of_an_experiment_are_shown_under_its_heading(done: Path, tmp_path: Path) -> None:
    """notes.md's ``## post`` section appears in the post subsection only, marked hand-written."""
    clone = tmp_path / "clone"
    shutil.copytree(done / "plotdata", clone / "plotdata")
    for name in ("results.csv", "metadata.json"):
        shutil.copy(done / name, clone / name)
    (clone / "notes.md").write_text("# Notes\n\n## post\n\nThe tool reaches the post\nafter half a second.\n")
    assert main(["report", str(clone)]) == 0
    md = (clone / "report.md").read_text()
    section = md[md.index("### post") : md.index("## Figures")]
    assert "**Why** (hand-written, `notes.md`): The tool reaches the post after half a second." in section
    assert md.count("The tool reaches the post") == 1
    assert "The tool reaches the post" not in (done / "report.md").read_text()


def test_the_figure_draws_each_limits_safety_distance_and_every_panels_methods() -> None:
    """A limit without ``distance`` has the default d_s = 2 cm; the legend lists the curves of every panel."""
    config = scene_run(
        "qp", [{"type": "collision"}, {"type": "collision", "pairs": [["robot", "robot"]], "distance": 0.01}]
    )
    assert safety_distances(SimpleNamespace(config=config)) == [0.02, 0.01]  # type: ignore[arg-type]
    assert safety_distances(SimpleNamespace(config=scene_run("pseudoinverse"))) == []  # type: ignore[arg-type]
    axes = Figure().subplots(1, 2)
    axes[0].plot([0, 1], label="qp")
    axes[1].plot([0, 1], label="pseudoinverse")
    axes[1].plot([1, 0], label="qp")
    legend_outside(axes[1], axes)
    assert [t.get_text() for t in axes[1].get_legend().get_texts()] == ["qp", "pseudoinverse"]
