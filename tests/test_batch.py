"""The batched engine against the per-run engine: traces, metrics, faults, and how runs are grouped."""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from redqp.batched import simulate_batch
from redqp.compose.build import RunSetup, build
from redqp.config.comparison import load_plan
from redqp.config.plan import PlannedRun
from redqp.config.schema import RunConfig
from redqp.costs import CustomCost
from redqp.errors import InputError
from redqp.execution.batched import batch_key, plan_tasks
from redqp.experiments import paper_run
from redqp.resolvers.methods import CLOSED_FORM, QP_METHODS
from redqp.resolvers.qp.solvers import as_solver
from redqp.results.metrics import compute_metrics
from redqp.simulation.loop import spectral_norm, spectral_norms
from redqp.simulation.trace import Trace
from redqp.status import RunStatus

ROOT = Path(__file__).resolve().parents[1]
#: Metrics that are wall-clock times, not results.
TIMINGS = {"solve_time_median_us", "solve_time_p99_us"}
#: Absolute floor of the metric comparison: the round-off of positions [m] and angles [rad] of
#: order 1 after 10⁴ steps (the two engines evaluate M a + C q̇ + g in different orders).
FLOOR = 1e-12


def _variant(method: str, alpha: float, seed: int, perturbed: bool, noise: bool, duration: float) -> RunConfig:
    data = paper_run("joint_limits", alpha=alpha).model_dump()
    data.update(seed=seed, duration=duration)
    data["outer"]["method"] = method
    if method.startswith("qp"):
        data["outer"]["limits"] = [{"type": "position"}]
    if perturbed:
        data["inner"]["model"] = "perturbed"
        data["inner"]["perturbation"] = {"mass": 0.2, "inertia": 0.2, "com": 0.2, "random": True}
    if noise:
        data["plant"]["sensor"].update(position_noise_deg=0.001, velocity_noise_deg=0.05)
    return RunConfig.model_validate(data)


def _compare(
    configs: list[RunConfig], adjust: Callable[[int, RunSetup], None] | None = None
) -> tuple[list[Trace], list[Trace]]:
    """Each run alone and all in one batch: equal statuses, lengths, states and metrics.

    ``adjust(i, setup)``, when given, changes run ``i``'s built components (the same way for both engines).
    """

    def setups() -> list[RunSetup]:
        built = [build(c) for c in configs]
        for i, setup in enumerate(built):
            if adjust is not None:
                adjust(i, setup)
        return built

    serial = [setup.simulate() for setup in setups()]
    batched = simulate_batch(
        setups(), configs[0].duration, configs[0].control_period,
        transient=[c.transient for c in configs], every=configs[0].trace.every,
    )  # fmt: skip
    for one, many, config in zip(serial, batched, configs, strict=True):
        assert many.status is one.status
        assert many.length == one.length
        for field in ("q", "qd"):
            np.testing.assert_allclose(many[field], one[field], rtol=0, atol=1e-9)
        a, b = compute_metrics(one, config.transient).as_dict(), compute_metrics(many, config.transient).as_dict()
        for name in a.keys() - TIMINGS:
            assert b[name] == pytest.approx(a[name], rel=1e-9, abs=FLOOR, nan_ok=True), name
    return serial, batched


@pytest.mark.parametrize("method", CLOSED_FORM + QP_METHODS)
def test_a_batch_reproduces_the_per_run_engine(method: str) -> None:
    """Every batchable method, with α, seeds, perturbed inner models and sensor noise differing per simulation."""
    configs = [
        _variant(method, 0.0, 0, False, False, 1.5),
        _variant(method, -20.0, 1, True, False, 1.5),
        _variant(method, -20.0, 2, True, True, 1.5),
    ]
    _compare(configs)


def test_the_damped_pseudoinverse_batch_damps_near_a_singularity() -> None:
    """The batched SVD damping equals the per-run law where it binds (σ_min < ε on the whole path).

    The paper arm's smallest singular value over the first half second of the joint-limit circle
    is about 0.354 m/rad; with ε = 0.7 and 0.8 m/rad (each run its own) the damping acts at every
    step, and it changes
    the motion (the undamped run differs by far more than the engines' round-off).
    """
    epsilons, damping = (0.7, 0.8), (0.2, 0.3)
    configs = []
    for eps, lam in zip(epsilons, damping, strict=True):
        data = _variant("damped_pseudoinverse", 0.0, 0, False, False, 0.5).model_dump()
        data["outer"].update(damping_epsilon=eps, damping_max=lam)
        configs.append(RunConfig.model_validate(data))
    serial, _ = _compare(configs)
    robot = build(configs[0]).robot
    sigma_min = np.array([np.linalg.svd(robot.jacobian(q), compute_uv=False)[-1] for q in serial[0]["q"]])
    assert sigma_min.max() < min(epsilons)
    undamped = build(_variant("pseudoinverse", 0.0, 0, False, False, 0.5)).simulate()
    assert np.abs(undamped["q"] - serial[0]["q"]).max() > 1e-6


def _weighted_cosine(weight: float) -> CustomCost:
    """``H(q) = w Σ cos q_i`` with ``∇H = −w sin q``: one function per weight, all named ``custom``."""
    return CustomCost(lambda q: weight * float(np.cos(q).sum()), lambda q: -weight * np.sin(q))


@pytest.mark.parametrize("method", ["pseudoinverse", "qp"])
def test_different_custom_costs_in_one_batch_are_each_runs_own(method: str) -> None:
    """Two custom costs alike in name and unit, two runs each: every run follows its own ``H``."""
    costs = [_weighted_cosine(0.1), _weighted_cosine(0.5)] * 2

    def own_cost(i: int, setup: RunSetup) -> None:
        setup.cost = setup.resolver.cost = costs[i]

    configs = [_variant(method, 2.0, i, False, False, 0.3) for i in range(4)]
    serial, batched = _compare(configs, own_cost)
    q0 = build(configs[0]).q0
    assert batched[1]["cost"][0] == pytest.approx(0.5 * np.cos(q0).sum())
    assert batched[0]["cost"][0] == pytest.approx(0.1 * np.cos(q0).sum())
    assert np.abs(serial[1]["q"] - serial[0]["q"]).max() > 1e-6  # the two costs move the arm differently


def test_different_custom_solvers_in_one_batch_each_solve_their_own_runs() -> None:
    """Two callable solvers in one QP batch: each is called for its own run's steps only, as alone."""
    import qpsolvers

    calls = [0, 0]

    def counting(index: int) -> Callable[[qpsolvers.Problem, object], object]:
        def solve(problem: qpsolvers.Problem, initvals: object) -> object:
            calls[index] += 1
            return qpsolvers.solve_problem(problem, solver="daqp").x

        return solve

    solvers = [counting(0), counting(1), None, None]

    def own_solver(i: int, setup: RunSetup) -> None:
        if solvers[i] is not None:
            setup.resolver.solver = as_solver(solvers[i])  # type: ignore[attr-defined]

    configs = [_tight("qp", 0.0, i, False, {"q3": [-150.0, 130.0]}) for i in range(4)]
    configs = [c.model_copy(update={"duration": 0.3}) for c in configs]
    _, batched = _compare(configs, own_solver)
    steps = len(batched[0]["t"])
    assert calls == [2 * steps, 2 * steps]  # once per step alone, once per step in the batch


def test_real_arms_with_damping_pose_tasks_and_body_frames() -> None:
    """The Gen3 pose task (log-map error, passive torques and implicit damping) and the UR5e body frame."""
    plan = load_plan(ROOT / "comparisons" / "arms" / "comparison.yaml")
    for experiment in ("gen3_pose", "ur5e_position"):
        runs = [r for r in plan.runs if r.experiment == experiment and r.config.outer.method == "pseudoinverse"]
        configs = [r.config.model_copy(update={"duration": 0.4}) for r in runs]
        assert len(configs) == 2
        _compare(configs)


def test_a_diverging_run_leaves_its_batch() -> None:
    """A run whose task gain makes the sampled loop unstable (K T = 3) stops where it stops alone; the others go on."""
    data = _variant("pseudoinverse", 0.0, 0, False, False, 1.0).model_dump()
    data["plant"]["saturate"] = False
    good = RunConfig.model_validate(data)
    data["outer"]["K"] = 3000.0
    bad = RunConfig.model_validate(data)
    serial, batched = _compare([good, bad, good])
    assert batched[1].status is RunStatus.DIVERGED
    assert batched[1].length == 14
    assert batched[1].detail == serial[1].detail == "joint speed above 1000 rad/s at t = 0.014 s"
    assert [t.status for t in (batched[0], batched[2])] == [RunStatus.OK] * 2
    assert batched[0].length == batched[2].length == 1000


def test_runs_that_cannot_step_together_are_refused() -> None:
    """An approach phase is the per-run engine's: the batched engine says so."""
    config = paper_run("joint_limits")
    with_approach = config.model_copy(update={"approach": config.approach.model_copy(update={"enabled": True})})
    with pytest.raises(InputError, match="approach phase"):
        simulate_batch([build(with_approach), build(with_approach)], 0.01, 1e-3, transient=[0.0, 0.0])


@pytest.mark.parametrize(("m", "n"), [(2, 3), (3, 3), (3, 7), (6, 7)])
def test_spectral_norms_match_the_scalar_closed_forms(m: int, n: int) -> None:
    jac = np.random.default_rng(m * n).normal(size=(20, m, n))
    jac[0] = 0.0
    expected = [spectral_norm(j) for j in jac]
    np.testing.assert_allclose(spectral_norms(jac), expected, rtol=1e-12, atol=0)
    np.testing.assert_allclose(expected[1:], np.linalg.norm(jac[1:], 2, axis=(1, 2)), rtol=1e-10)


def test_runs_are_grouped_by_what_they_share() -> None:
    """In the paper comparison mink runs alone, the others batch by method and limits (across experiments)."""
    plan = load_plan(ROOT / "comparisons" / "paper" / "comparison.yaml")
    tasks = plan_tasks(plan.runs, "batched")
    assert sum(len(t) for t in tasks) == len(plan.runs)
    for task in tasks:
        keys = {batch_key(r.config) for r in task}
        assert len(keys) == 1
        if task[0].config.outer.method == "mink":
            assert len(task) == 1
            assert keys == {None}
        else:
            assert {r.config.outer.method for r in task} == {task[0].config.outer.method}
            assert {str(r.config.outer.limits) for r in task} == {str(task[0].config.outer.limits)}
    sizes = {(t[0].config.outer.method, len(t[0].config.outer.limits)): len(t) for t in tasks}
    # pseudoinverse: all 9 runs; the QP loops: 4 with the position limit, 5 without
    assert sizes == {("pseudoinverse", 0): 9, ("qp", 1): 4, ("qp", 0): 5, ("qp_soft", 1): 4, ("qp_soft", 0): 5,
                     ("mink", 1): 1, ("mink", 0): 1}  # fmt: skip
    assert all(len(t) == 1 for t in plan_tasks(plan.runs, "serial"))


def test_big_groups_are_cut_so_that_every_worker_has_a_batch() -> None:
    configs = [_variant("pseudoinverse", -1.0 * i, i, False, False, 1.0) for i in range(16)]
    plan_runs = [type("R", (), {"config": c, "name": f"r{i}"})() for i, c in enumerate(configs)]
    assert [len(t) for t in plan_tasks(plan_runs, "batched", jobs=1)] == [16]  # type: ignore[arg-type]
    assert [len(t) for t in plan_tasks(plan_runs, "batched", jobs=2)] == [8, 8]  # type: ignore[arg-type]


def test_runs_with_different_costs_and_ranges_share_a_batch() -> None:
    """The paper's three costs and the tightened range in one batch, each run as on its own."""
    plan = load_plan(ROOT / "comparisons" / "paper" / "comparison.yaml")
    runs = [r for r in plan.runs if r.config.outer.method == "pseudoinverse"]
    assert len({batch_key(r.config) for r in runs}) == 1
    assert {r.config.outer.cost for r in runs} == {"joint_limits", "potential_energy", "manipulability"}
    _compare([r.config.model_copy(update={"duration": 0.5}) for r in runs])


def test_plants_that_differ_in_their_dynamics_are_refused() -> None:
    """A plant with other joint damping cannot share a batch (its run steps alone)."""
    data = paper_run("joint_limits").model_dump()
    other = RunConfig.model_validate({**data, "plant": {**data["plant"], "friction": {"viscous": 1.0}}})
    with pytest.raises(InputError, match="share their dynamics"):
        simulate_batch([build(paper_run("joint_limits")), build(other)], 0.01, 1e-3, transient=[0.0, 0.0])


def test_a_run_that_cannot_be_built_leaves_its_batch(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """execute_batch: a run whose build raises is an error row; the others run in lockstep and are ok."""
    import redqp.execution.tasks as tasks

    configs = [_variant("pseudoinverse", -1.0 * i, 0, False, False, 0.2) for i in range(5)]
    runs = [PlannedRun(f"r{i}", "x", c.model_copy(update={"name": f"r{i}"})) for i, c in enumerate(configs)]
    real = tasks.build

    def flaky(config: RunConfig, base_dir: Path | None = None) -> object:
        if config.name == "r2":
            raise RuntimeError("boom")
        return real(config, base_dir)

    monkeypatch.setattr(tasks, "build", flaky)
    rows = tasks.execute_batch(runs, [tmp_path / f"{r.name}.npz" for r in runs], [f"{r.name}.npz" for r in runs])
    assert [(r["status"], r["engine"]) for r in rows] == [("ok", "batched")] * 2 + [("error", "")] + [
        ("ok", "batched")
    ] * 2
    assert rows[2]["detail"] == "RuntimeError: boom"


@pytest.mark.parametrize("method", ["pseudoinverse", "qp"])
def test_a_run_does_not_depend_on_the_batch_it_is_in(method: str) -> None:
    """The same runs in a batch of 3 and inside a batch of 6 give bit-identical traces and tallies.

    So a batch cut differently (other ``--jobs``) or a retried Dask task gives the same results.
    """
    configs = [_variant(method, -5.0 * i, i, i % 2 == 1, i % 3 == 0, 0.5) for i in range(6)]
    small = simulate_batch([build(c) for c in configs[:3]], 0.5, 1e-3, transient=[0.1] * 3)
    large = simulate_batch([build(c) for c in configs], 0.5, 1e-3, transient=[0.1] * 6)
    for one, other in zip(small, large[:3], strict=False):
        for field in ("q", "qd", "tau_cmd", "v_d", "error_norm", "cost"):
            np.testing.assert_array_equal(one[field], other[field])
        assert one.summary.keys() == other.summary.keys()
        for key, value in one.summary.items():
            assert other.summary[key] == value or (np.isnan(value) and np.isnan(other.summary[key])), key


def test_estimated_cost_counts_steps_and_the_batched_share() -> None:
    """Longer runs cost more; a batch of B runs costs less than B runs alone; mink more than the pseudoinverse."""
    from redqp.execution.batched import estimated_cost

    plan = load_plan(ROOT / "comparisons" / "paper" / "comparison.yaml")
    by_method = {m: [r for r in plan.runs if r.config.outer.method == m] for m in ("pseudoinverse", "mink")}
    one = estimated_cost(by_method["pseudoinverse"][:1])
    assert estimated_cost(by_method["pseudoinverse"]) < len(by_method["pseudoinverse"]) * one
    assert estimated_cost(by_method["mink"][:1]) > one
    short = by_method["pseudoinverse"][0]
    half = PlannedRun(short.name, short.experiment, short.config.model_copy(update={"duration": 10.0}))
    assert estimated_cost([half]) == pytest.approx(one / 2)


def _tight(method: str, alpha: float, seed: int, noise: bool, limits_deg: dict[str, list[float]]) -> RunConfig:
    data = _variant(method, alpha, seed, False, noise, 1.5).model_dump()
    data["robot"]["limits_deg"] = limits_deg
    return RunConfig.model_validate(data)


@pytest.mark.parametrize("method", ["qp", "qp_soft", "qp_slack"])
def test_the_stacked_qp_reproduces_the_per_run_engine_where_limits_bind(
    method: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The vectorised QP path, with the joint limits binding, and a run whose problem has no solution.

    The paper's tightened range (q1 sits at its 360° bound from 0.7 s on) in three runs; in the
    fourth, q2 and q3 are held within ±0.001° of their start, so the strict task J v = u cannot be
    met under the box and that run takes its own resolver's fallback at every step.
    """
    import redqp.batched.engine as engine_module
    from redqp.batched.qp import BatchQP

    built: list[object] = []
    real = engine_module.batch_outer_loop

    def spy(resolvers: list[object]) -> object:
        built.append(real(resolvers))  # type: ignore[arg-type]
        return built[-1]

    monkeypatch.setattr(engine_module, "batch_outer_loop", spy)
    tight = {"q3": [-150.0, 130.0]}
    start = np.degrees(build(paper_run("joint_limits")).q0)
    held = {**tight, "q2": [start[1] - 1e-3, start[1] + 1e-3], "q3": [start[2] - 1e-3, start[2] + 1e-3]}
    configs = [
        _tight(method, 0.0, 0, False, tight),
        _tight(method, -20.0, 1, False, tight),
        _tight(method, 0.0, 2, True, tight),
        _tight(method, 0.0, 3, False, held),
    ]
    serial, batched = _compare(configs)
    (outer,) = built
    assert isinstance(outer, BatchQP)
    counts = {name: by_sim.tolist() for name, by_sim in outer.solved_by.items()}
    assert min(counts["first_iterate"][:3]) > 0, counts  # nothing binds: the first iterate, vectorised
    assert min(counts["backend"][0], counts["backend"][2]) > 0, counts  # α = 0: q1 binds (DAQP)
    assert counts["backend"][1] == 0, counts  # α = −20 keeps every joint inside
    assert max(serial[0]["limit_violation"]) == 0.0  # the binding run stays in its range
    if method == "qp":  # only the strict task is infeasible: that run fell back at every step
        assert batched[3]["failed"].all()
        assert counts["resolver"] == [0, 0, 0, len(batched[3]["failed"])]
    else:
        assert not batched[3]["failed"].any()


def test_the_plants_pass_serves_only_the_runs_it_describes() -> None:
    """Ideal sensors on the plant's own model read the plants' stages; perturbed or noisy runs evaluate their own."""
    from redqp.batched.engine import _Batched

    configs = [_variant("pseudoinverse", -20.0 * (i % 2), i, i == 2, i == 3, 0.3) for i in range(4)]
    engine = _Batched([build(c) for c in configs], 1e-3, [0.0] * 4, 1)
    assert engine.controller.shared.tolist() == [True, True, False, False]
    assert engine.plants.batch.persistent


@pytest.mark.parametrize("method", ["pseudoinverse", "qp"])
def test_reading_the_plants_pass_changes_nothing(method: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Controllers that read the plants' stages give the traces and tallies of their own pass, bit for bit."""
    import redqp.batched.engine as engine_module

    configs = [_variant(method, -5.0 * i, i, i == 2, False, 0.4) for i in range(4)]
    shared = simulate_batch([build(c) for c in configs], 0.4, 1e-3, transient=[0.1] * 4)
    monkeypatch.setattr(engine_module, "same_forward", lambda plant, model: False)
    own = simulate_batch([build(c) for c in configs], 0.4, 1e-3, transient=[0.1] * 4)
    for one, other in zip(shared, own, strict=True):
        assert one.length == other.length == 400
        for name in one.data.keys() - {"solve_time"}:
            np.testing.assert_array_equal(one[name], other[name], err_msg=name)
        for key, value in one.summary.items():
            assert other.summary[key] == value or (np.isnan(value) and np.isnan(other.summary[key])), key


def test_same_forward_compares_what_the_stages_read() -> None:
    """The plant's model (damping, friction loss, no actuation) matches its controller's; other inertias do not."""
    from redqp.batched.models import same_forward

    data = paper_run("joint_limits").model_dump()
    data["plant"]["friction"] = {"viscous": 0.5, "coulomb": 0.2}
    setup = build(RunConfig.model_validate(data))
    plant, model = setup.plant.model, setup.robot.mj_model
    assert not np.array_equal(plant.dof_damping, model.dof_damping)
    assert not np.array_equal(plant.dof_frictionloss, model.dof_frictionloss)
    assert plant.opt.disableflags != model.opt.disableflags
    assert same_forward(plant, model)
    ranged = copy.deepcopy(model)
    ranged.jnt_range[2] = [-1.0, 1.0]
    assert same_forward(plant, ranged)
    for field in ("body_mass", "dof_armature", "body_ipos", "jnt_axis"):
        other = copy.deepcopy(model)
        getattr(other, field)[1] += 0.01
        assert not same_forward(plant, other), field
    other = copy.deepcopy(model)
    other.opt.timestep = 2 * model.opt.timestep
    assert not same_forward(plant, other)


def test_a_decimated_trace_keeps_every_periods_tally() -> None:
    """Every 7th period recorded, the tally still counts every period (in blocks), as with all recorded, bit for bit."""
    configs = []
    for alpha, gain, perturbed in ((0.0, 35.0, False), (0.0, 3000.0, False), (-20.0, 35.0, True)):  # 2nd diverges
        data = _variant("pseudoinverse", alpha, 1, perturbed, perturbed, 1.2).model_dump()
        data["plant"]["saturate"] = False
        data["outer"]["K"] = gain
        configs.append(RunConfig.model_validate(data))
    full = simulate_batch([build(c) for c in configs], 1.2, 1e-3, transient=[0.1] * 3)
    decimated = simulate_batch([build(c) for c in configs], 1.2, 1e-3, transient=[0.1] * 3, every=7)
    assert [t.length for t in decimated] == [172, 2, 172]
    for one, other in zip(full, decimated, strict=True):
        np.testing.assert_array_equal(one["q"][::7], other["q"])
        assert one.summary.keys() == other.summary.keys()
        for key, value in one.summary.items():
            assert other.summary[key] == value or (np.isnan(value) and np.isnan(other.summary[key])), key
