"""The paper's four claims (see ``docs/reconstruction.md``), checked on the typed results table.

Each claim is evaluated per outer-loop method from the measured numbers; nothing is hard-coded
but the claims themselves, the paper's α values and the stated thresholds. The paper's own method
is the pseudoinverse; the other methods are shown against the same claim for comparison. The
results are ``results.csv`` as read by :func:`redqp.results.table.read_table`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pandas as pd

from redqp.status import RunStatus

#: The paper's experiments, by the experiment name used in comparisons, with their cost.
PAPER_COSTS: dict[str, str] = {
    "joint_limits": "joint_limits",
    "potential_energy": "potential_energy",
    "manipulability": "manipulability",
}
#: Claim 1: "small and about the same" means that for every α the largest error after the
#: transient stays below this [m] (0.1 % of the paper's 0.1 m circle radius), so errors across α
#: differ by less than it too. The ratio largest/smallest is shown for information only: at
#: micrometre level it says nothing about the task.
SMALL_ERROR = 1e-4
PAPER_METHOD = "pseudoinverse"


@dataclass(frozen=True)
class Claim:
    """One claim with its evidence.

    Attributes:
        number: 1 to 4.
        statement: The claim, in the paper's terms.
        criterion: How it is decided from the numbers.
        headers: Column names of the evidence table.
        rows: The evidence table, one row per (experiment and) method.
        holds: Whether it holds for the paper's method; ``None`` when it cannot be evaluated.
        summary: One sentence with the verdict and the methods it holds for.
    """

    number: int
    statement: str
    criterion: str
    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    holds: bool | None
    summary: str


def _rows(table: pd.DataFrame, experiment: str) -> pd.DataFrame:
    """The ``ok`` runs of ``experiment`` with the paper's cost for it."""
    cost = PAPER_COSTS[experiment]
    return table[(table["experiment"] == experiment) & (table["cost"] == cost) & (table["status"] == RunStatus.OK)]


def _methods(rows: pd.DataFrame) -> list[str]:
    return list(dict.fromkeys(rows["method"]))


def _at(rows: pd.DataFrame, method: str, alpha: float, key: str) -> float:
    """``key`` of the first run of ``method`` at ``alpha`` (NaN when there is none)."""
    for run in rows[rows["method"] == method].itertuples(index=False):
        if math.isclose(run.alpha, alpha, abs_tol=1e-12):
            return float(getattr(run, key))
    return math.nan


def _fmt(value: float, spec: str = ".4g") -> str:
    return "—" if math.isnan(value) else format(value, spec)


def _verdict(ok: bool | None) -> str:
    return {True: "holds", False: "does not hold", None: "not evaluated"}[ok]


def _summary(number: int, per_method: dict[str, bool | None], detail: str = "") -> tuple[bool | None, str]:
    paper = per_method.get(PAPER_METHOD)
    others = {m: ok for m, ok in per_method.items() if m != PAPER_METHOD}
    held = [m for m, ok in others.items() if ok]
    failed = [m for m, ok in others.items() if ok is False]
    text = f"Claim {number} {_verdict(paper)} for the paper's method ({PAPER_METHOD}){detail}"
    if held:
        text += f"; of the other methods it holds for {', '.join(held)}"
    if failed:
        text += f"; it does not hold for {', '.join(failed)}"
    return paper, text + "."


def claim_error(rows: pd.DataFrame) -> Claim:
    """Claim 1: the task error stays small and about the same whatever α."""
    table = []
    per_method: dict[str, bool | None] = {}
    paper_by_experiment: dict[str, bool | None] = {}
    for experiment in PAPER_COSTS:
        exp_rows = _rows(rows, experiment)
        for method in _methods(exp_rows):
            mine = exp_rows[exp_rows["method"] == method]
            errors = [(float(a), float(e)) for a, e in zip(mine["alpha"], mine["max_error"], strict=True)]
            values = [e for _, e in errors if not math.isnan(e)]
            reasons = []
            if len(values) < 2:
                ok: bool | None = None
                ratio = math.nan
            else:
                ratio = max(values) / min(values) if min(values) > 0 else math.inf
                if max(values) >= SMALL_ERROR:
                    reasons.append(f"an error ≥ {SMALL_ERROR:g} m")
                ok = not reasons
            listing = ", ".join(f"α={a:g}: {_fmt(e, '.2e')}" for a, e in errors)
            verdict = _verdict(ok) + (f" ({'; '.join(reasons)})" if reasons else "")
            table.append((experiment, method, listing, _fmt(ratio, ".3g"), verdict))
            previous = per_method.get(method, True)
            per_method[method] = None if ok is None or previous is None else bool(previous and ok)
            if method == PAPER_METHOD:
                paper_by_experiment[experiment] = ok
    good = [e for e, ok in paper_by_experiment.items() if ok]
    bad = [e for e, ok in paper_by_experiment.items() if ok is False]
    detail = ""
    if good or bad:
        parts = ([f"it holds in {', '.join(good)}"] if good else []) + ([f"not in {', '.join(bad)}"] if bad else [])
        detail = f" ({'; '.join(parts)})"
    holds, summary = _summary(1, per_method, detail)
    return Claim(
        1,
        "The operational error norm stays small and about the same whatever α is (Figs. 5, 7, 9).",
        f"in each experiment, the largest error after the transient is below {SMALL_ERROR:g} m for every α "
        "(so the errors across α also differ by less than that)",
        ("experiment", "method", "max error [m] per α", "largest / smallest", "verdict"),
        tuple(table),
        holds,
        summary,
    )


def _two_alpha_claim(
    rows: pd.DataFrame,
    number: int,
    experiment: str,
    alpha: float,
    higher: bool,
    statement: str,
    name: str,
) -> Claim:
    exp_rows = _rows(rows, experiment)
    table = []
    per_method: dict[str, bool | None] = {}
    for method in _methods(exp_rows):
        h0 = _at(exp_rows, method, 0.0, "cost_final")
        h1 = _at(exp_rows, method, alpha, "cost_final")
        ok = None if math.isnan(h0) or math.isnan(h1) else (h1 > h0 if higher else h1 < h0)
        per_method[method] = ok
        table.append((method, _fmt(h0), _fmt(h1), _fmt(h1 - h0, "+.4g"), _verdict(ok)))
    holds, summary = _summary(number, per_method)
    relation = ">" if higher else "<"
    return Claim(
        number,
        statement,
        f"{name} at the end of tracking with α = {alpha:g} {relation} with α = 0 (experiment {experiment})",
        ("method", f"{name} final, α=0", f"{name} final, α={alpha:g}", "difference", "verdict"),
        tuple(table),
        holds,
        summary,
    )


def _direction(delta: float) -> str:
    if math.isnan(delta):
        return "—"
    return "raises U" if delta > 0 else "lowers U" if delta < 0 else "leaves U"


def claim_energy(rows: pd.DataFrame) -> Claim:
    """Claim 3: the potential energy moves with the sign of α (both signs run, directions reported)."""
    exp_rows = _rows(rows, "potential_energy")
    table = []
    per_method: dict[str, bool | None] = {}
    for method in _methods(exp_rows):
        u0 = _at(exp_rows, method, 0.0, "cost_final")
        um = _at(exp_rows, method, -0.32, "cost_final")
        up = _at(exp_rows, method, 0.32, "cost_final")
        ok = None if any(math.isnan(v) for v in (u0, um, up)) else (up > u0 > um)
        per_method[method] = ok
        table.append((method, _fmt(u0), _fmt(um), _fmt(up), _direction(um - u0), _direction(up - u0), _verdict(ok)))
    holds, summary = _summary(3, per_method)
    return Claim(
        3,
        "The potential energy moves with the sign of α (Fig. 8; the paper's text gives α = −0.32 yet says the "
        "energy increases when α > 0, so both signs are run).",
        "U at the end of tracking ordered U(α=+0.32) > U(α=0) > U(α=−0.32) (experiment potential_energy); "
        "the columns say which way each sign moves U",
        ("method", "U final, α=0 [J]", "α=−0.32 [J]", "α=+0.32 [J]", "α=−0.32", "α=+0.32", "verdict"),
        tuple(table),
        holds,
        summary,
    )


def paper_claims(rows: pd.DataFrame) -> list[Claim] | None:
    """The four claims on the typed results table, or ``None`` when it holds none of the paper's experiments."""
    if all(_rows(rows, e).empty for e in PAPER_COSTS):
        return None
    return [
        claim_error(rows),
        _two_alpha_claim(
            rows,
            2,
            "joint_limits",
            -20.0,
            higher=False,
            statement="With α = −20 the joint-limit cost ends lower than with α = 0 (Fig. 6).",
            name="H",
        ),
        claim_energy(rows),
        _two_alpha_claim(
            rows,
            4,
            "manipulability",
            45.0,
            higher=True,
            statement="With α = 45 the manipulability ends higher than with α = 0 (Fig. 10).",
            name="w",
        ),
    ]
