"""The collisions section of the report: the minimum-distance table and the distance figure."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from redqp.cli import main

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
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert float(cells[2]) < 0  # min distance [mm]: the tool went into the post
        assert float(cells[3]) > 0  # contact time [s]
        assert cells[4] == "collided"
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
