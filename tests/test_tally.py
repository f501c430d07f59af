"""The tally: a run's statistics over every tracking step, for one run or a batch, in blocks of any size."""

from __future__ import annotations

import math

import numpy as np
import pytest

import redqp.simulation.tally as tally_module
from redqp.simulation.tally import STATISTICS, TALLIED, Tally

N = 3


def _rows(steps: int, nsim: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    rows = {name: rng.uniform(0.0, 1.0, (steps, nsim)) for name in TALLIED}
    rows["t"] = np.broadcast_to((np.arange(steps) * 1e-3)[:, None], (steps, nsim)).copy()
    rows["qd"], rows["v_d"] = rng.normal(size=(steps, nsim, N)), rng.normal(size=(steps, nsim, N))
    rows["saturated"], rows["failed"] = rows["saturated"] > 0.5, rows["failed"] > 0.8
    rows["jacobian_norm"][3, 0] = np.nan  # a NaN is ignored by the maxima
    return rows


def _reference(rows: dict[str, np.ndarray], sim: int, count: int, transient: float) -> dict[str, float]:
    """The statistics from their definitions, one step at a time in plain Python."""
    nan = math.nan
    out = dict.fromkeys(STATISTICS, nan)
    out.update(tracking_start=0.0, transient=transient, tracking_steps=count, saturated=0, failed=0)
    out.update(error_sum_sq=0.0, error_max=0.0, orientation_sum_sq=0.0, orientation_max=0.0, steady_steps=0)
    out.update(limit_violation_max=0.0, jacobian_norm_max=0.0)
    for k in range(count):
        value = {name: rows[name][k, sim] for name in TALLIED}
        dv = value["v_d"] - value["qd"]
        dv_sq = float(sum(d * d for d in dv))
        for name, v in (("error", value["error_norm"]), ("cost", value["cost"]), ("velocity_error_sq", dv_sq),
                        ("orientation", value["orientation_error"])):  # fmt: skip
            if k == 0:
                out[f"{name}_initial"] = float(v)
            out[f"{name}_final"] = float(v)
        if value["t"] >= transient - 1e-12:
            out["steady_steps"] += 1
            for name in ("error", "orientation"):
                v = float(value["error_norm" if name == "error" else "orientation_error"])
                out[f"{name}_sum_sq"] += v * v
                out[f"{name}_max"] = max(out[f"{name}_max"], v)
        out["limit_violation_max"] = max(out["limit_violation_max"], float(value["limit_violation"]))
        if not math.isnan(value["jacobian_norm"]):
            out["jacobian_norm_max"] = max(out["jacobian_norm_max"], float(value["jacobian_norm"]))
        out["saturated"] += bool(value["saturated"])
        out["failed"] += bool(value["failed"])
    return out


def _check(tally: Tally, rows: dict[str, np.ndarray], counts: list[int], transient: list[float]) -> None:
    for i, count in enumerate(counts):
        got, expected = tally.as_dict(i), _reference(rows, i, count, transient[i])
        assert got.keys() == expected.keys()
        for name, value in expected.items():
            assert got[name] == pytest.approx(value, rel=1e-12, nan_ok=True), (i, name)


def test_the_tally_counts_each_runs_rows_up_to_where_it_stopped() -> None:
    """Runs that stop at different steps count their own rows; steady statistics start at each run's transient."""
    rows, counts, transient = _rows(40, 4, 5), [40, 12, 0, 27], [0.0, 0.005, 0.02, 0.03]
    tally = Tally(4, 0.0, transient, True)
    tally.count_rows(rows, counts)
    _check(tally, rows, counts, transient)
    assert tally.as_dict(1)["steady_steps"] == 7  # steps 5..11 of run 1
    assert tally.as_dict(2)["tracking_steps"] == 0.0
    assert np.isnan(tally.as_dict(2)["error_final"])


def test_blocks_of_any_size_give_the_whole_count_bit_for_bit() -> None:
    """Counting rows in blocks (the buffered path of a decimated trace) equals counting them at once, exactly."""
    rows, counts, transient = _rows(40, 4, 7), np.array([40, 12, 0, 27]), [0.0, 0.005, 0.02, 0.03]
    whole = Tally(4, 0.0, transient, True)
    whole.count_rows(rows, counts)
    for cut in (1, 15, 39):
        parts = Tally(4, 0.0, transient, True)
        parts.count_rows({k: v[:cut] for k, v in rows.items()}, np.minimum(counts, cut))
        parts.count_rows({k: v[cut:] for k, v in rows.items()}, np.maximum(counts - cut, 0))
        for i in range(4):
            np.testing.assert_equal(parts.as_dict(i), whole.as_dict(i))


def test_put_buffers_steps_and_counts_them_as_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    """One step at a time through the buffer (blocks of 7 steps, the last one partial) equals count_rows of all rows."""
    monkeypatch.setattr(tally_module, "BLOCK", 7)
    rows, counts = _rows(25, 1, 9), [25]
    whole = Tally(1, 0.0, 0.004, False)
    whole.count_rows(rows, counts)
    stepped = Tally(1, 0.0, 0.004, False)
    stepped.buffer(N, 25)
    for k in range(25):
        stepped.put(True, tuple(rows[name][k, 0] for name in TALLIED))
    assert stepped._filled == 25 % 7  # three full blocks counted on the way
    stepped.flush()
    np.testing.assert_equal(stepped.as_dict(), whole.as_dict())
    assert np.isnan(whole.as_dict()["orientation_max"])  # no orientation rows: their statistics stay NaN
