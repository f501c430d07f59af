"""The report's Monte Carlo and robustness sections: the statistics, the computed sentences, regeneration."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from redqp.cli import main
from redqp.report.montecarlo import Estimate, group_runs, has_seed_axis, t_quantile_975
from redqp.report.robustness import _pairs as pairs_of
from redqp.report.robustness import read_notes, scenario_paragraph
from redqp.report.runs import RunView
from redqp.results.columns import COLUMNS
from redqp.results.table import typed

CONFIGS = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments"


def test_t_quantiles() -> None:
    """t_{0.975, df}: the published values for 1, 3 and 30 degrees of freedom, the normal quantile in the limit."""
    assert t_quantile_975(1) == pytest.approx(12.706204736, rel=1e-9)
    assert t_quantile_975(3) == pytest.approx(3.182446305, rel=1e-9)
    assert t_quantile_975(30) == pytest.approx(2.042272456, rel=1e-9)
    assert t_quantile_975(10**7) == pytest.approx(1.959963985, rel=1e-6)
    with pytest.raises(ValueError, match="degrees of freedom must be >= 1, got 0"):
        t_quantile_975(0)


def test_estimate_is_the_t_interval() -> None:
    """Mean ± t·s/√n, NaN values skipped, no interval for a single run."""
    values = [1.0, 2.0, 3.0, 4.0, math.nan]
    est = Estimate.of(values)
    half = 3.182446305 * float(np.std([1, 2, 3, 4], ddof=1)) / 2.0
    assert (est.n, est.mean) == (4, 2.5)
    assert est.half_width == pytest.approx(half)
    assert (est.low, est.high) == pytest.approx((2.5 - half, 2.5 + half))
    one = Estimate.of([7.0])
    assert (one.n, one.mean) == (1, 7.0)
    assert math.isnan(one.half_width)
    assert Estimate.of([]).n == 0


def _row(experiment: str, method: str, seed: int, rms: float, violation_deg: float = 0.0) -> RunView:
    row = {c: "0" for c in COLUMNS} | {
        "run": f"{experiment}/{method}/seed={seed}",
        "experiment": experiment,
        "method": method,
        "alpha": "-20.0",
        "status": "ok",
        "flags": "ok",
        "detail": "",
        "rms_error": repr(rms),
        "cost_final": "0.03",
        "max_limit_violation": repr(math.radians(violation_deg)),
        "seed": str(seed),
    }
    values = typed(pd.DataFrame([row], dtype=str), "rows").to_dict("records")[0]
    return RunView(row["run"], experiment, method, -20.0, row, values=values)


def test_scenario_sentences_are_computed_from_the_rows() -> None:
    """Which method degrades most, by how much, with the seeds' spread and the limit violations."""
    runs = [_row("nominal", "qp", 0, 1e-6), _row("nominal", "mink", 0, 1e-6)]
    runs += [_row("noise", "qp", s, 1e-4 * (1 + 0.01 * s), violation_deg=0.5) for s in range(4)]
    runs += [_row("noise", "mink", s, 2e-5 * (1 + 0.01 * s)) for s in range(4)]
    columns = [*COLUMNS, "seed"]
    assert has_seed_axis(runs, columns)
    groups = group_runs(runs, columns, set(COLUMNS))
    assert [(g.experiment, g.method, len(g.runs)) for g in groups] == [
        ("nominal", "qp", 1),
        ("nominal", "mink", 1),
        ("noise", "qp", 4),
        ("noise", "mink", 4),
    ]
    text = scenario_paragraph(pairs_of(groups, "noise"))
    assert text.startswith(
        "The RMS error grows most for qp: 1 µm → 102 µm (+100 µm), and least for mink: 1 µm → 20.3 µm "
        "(+19.3 µm); against nominal ×20.3 to ×102; their 95 % intervals do not overlap."
    )
    assert "Largest joint-range violation on the plant (nominal → here, mean over seeds): qp 0° → 0.5°." in text
    assert "No motor saturates." in text


def test_notes_sections(tmp_path: Path) -> None:
    """`notes.md`: text before any `##` is general, each `## name` section belongs to that experiment."""
    (tmp_path / "notes.md").write_text(
        "# Notes\n\nGeneral\ntext.\n\n## delay\n\nA late\nmeasurement.\n\nSecond paragraph.\n## noise\nNoisy.\n"
    )
    assert read_notes(tmp_path) == {
        "": "General text.",
        "delay": "A late measurement. Second paragraph.",
        "noise": "Noisy.",
    }
    assert read_notes(tmp_path / "missing") == {}


def test_runs_are_deterministic_for_a_seed() -> None:
    """Random model errors and sensor noise: the same seed gives the same trace, another seed another one."""
    import yaml

    from redqp.compose.build import run
    from redqp.config.schema import RunConfig

    data = yaml.safe_load((CONFIGS / "paper_joint_limits.yaml").read_text()) | {"duration": 0.3, "transient": 0.1}
    data["inner"] = {**data["inner"], "model": "perturbed", "perturbation": {"mass": 0.2, "com": 0.2, "random": True}}
    data["plant"] = {"sensor": {"position_noise_deg": 0.01, "velocity_noise_deg": 0.5}}
    first, again, other = (run(RunConfig.model_validate(data | {"seed": s})) for s in (5, 5, 6))
    for name in ("q", "tau_cmd", "error_norm"):
        assert np.array_equal(first[name], again[name])
    assert not np.array_equal(first["q"], other["q"])


def _digests(out: Path) -> dict[str, str]:
    files = [out / "report.md", out / "report.html", *sorted((out / "figures").glob("*.png"))]
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in files}


@pytest.mark.slow
def test_monte_carlo_report_end_to_end(tmp_path: Path) -> None:
    """A nominal run and a seeded scenario: both sections appear, with the notes, and `redqp report` is identical."""
    config = tmp_path / "mc.yaml"
    config.write_text(
        "name: mc\n"
        "base: {duration: 0.4, transient: 0.1}\n"
        "experiments:\n"
        f"  nominal: {{config: {CONFIGS / 'paper_joint_limits.yaml'}}}\n"
        "  noise:\n"
        f"    config: {CONFIGS / 'paper_joint_limits.yaml'}\n"
        "    set: {plant.sensor.position_noise_deg: 0.01}\n"
        "    grid: {seed: [3, 4]}\n"
        "grid: {outer.method: [pseudoinverse, damped_pseudoinverse]}\n"
    )
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.md").write_text("## noise\nThe outer loop feeds the noise back with gain K.\n")
    assert main(["run", str(config), "--out", str(out)]) == 0
    md = (out / "report.md").read_text()
    assert md.index("## Metrics") < md.index("## Monte Carlo over seeds") < md.index("## Robustness against")
    assert "| pseudoinverse | 0 | 2/2 |" in md
    assert "**Why** (hand-written, `notes.md`): The outer loop feeds the noise back with gain K." in md
    assert "its figures show the runs of its smallest seed only" in md
    assert "noise/pseudoinverse/seed=3" in md
    assert (out / "figures" / "robustness_rms.png").is_file()
    before = _digests(out)
    assert main(["report", str(out)]) == 0
    assert _digests(out) == before
