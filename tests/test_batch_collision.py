"""Collision runs on the batched engine against the per-run engine: traces, the plant's audit, the verdict.

The scene is the paper arm's joint-limit circle beside the post that link 3 sweeps into from about
3 s on under eq. (10) at α = 0 (:mod:`collision_scenes`): 3.5 s reach it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from collision_scenes import POST, post, scene_run
from redqp.batched import simulate_batch
from redqp.batched.engine import check_batchable
from redqp.compose.build import build
from redqp.config.schema import RunConfig
from redqp.execution.batched import batch_key
from redqp.registry import COLLISION_FORMS
from redqp.results.metrics import compute_metrics, judge
from redqp.simulation.trace import Trace
from redqp.status import RunStatus

#: Tracking time [s]: the unconstrained arm is inside the post from about 3 s on.
DURATION = 3.5
#: Each form's gain (as in the comparison of the obstacles).
GAINS = {"damper": 1.0, "discrete_cbf": 0.02, "cbf": 20.0}
#: What differs per simulation: α, the seed with sensor noise, a perturbed inner model, the penetration tolerance.
VARIANTS: tuple[dict[str, Any], ...] = (
    {},
    {"outer.alpha": -5.0},
    {"seed": 2, "plant.sensor": {"position_noise_deg": 0.001, "velocity_noise_deg": 0.05}},
    {"inner.model": "perturbed", "inner.perturbation": {"mass": 0.2, "inertia": 0.2, "com": 0.2, "random": True},
     "metrics.penetration_tolerance": 1e-4},
)  # fmt: skip


def _flags(trace: Trace, config: RunConfig) -> frozenset[RunStatus]:
    metrics = compute_metrics(trace, config.transient)
    flags, _ = judge(metrics, config, trace.status, trace.detail, trace.meta.get("collision"))
    return flags


def _both_engines(configs: list[RunConfig]) -> list[tuple[Trace, Trace, frozenset[RunStatus]]]:
    """Each run alone and all in one batch: equal traces, audits and verdicts; per run (per-run, batched, flags)."""
    assert len({batch_key(c) for c in configs}) == 1  # the plan would batch them together
    serial = [build(c).simulate() for c in configs]
    batched = simulate_batch(
        [build(c) for c in configs], DURATION, configs[0].control_period, transient=[c.transient for c in configs],
        every=configs[0].trace.every,
    )  # fmt: skip
    out = []
    for one, many, config in zip(serial, batched, configs, strict=True):
        assert many.status is one.status
        assert many.length == one.length
        # (eq. (10)'s batched J# rounds differently; the barrier's stiff gradient takes it to ~1e-9 rad/s in q̇)
        np.testing.assert_allclose(many["q"], one["q"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(many["qd"], one["qd"], rtol=0, atol=1e-8)
        # the per-period smallest plant distance [m]: both engines' audits, to round-off
        np.testing.assert_allclose(many["min_distance"], one["min_distance"], rtol=0, atol=1e-12)
        a, b = one.meta["collision"], many.meta["collision"]
        assert b["min_distance"] == pytest.approx(a["min_distance"], rel=0, abs=1e-12)
        assert math.isfinite(a["min_distance"])
        for key in ("contact_time", "influence_time", "min_pair", "collided", "detail", "pairs"):
            assert b[key] == a[key], key
        flags = _flags(one, config)
        assert _flags(many, config) == flags
        out.append((one, many, flags))
    return out


def _variants(method: str, limits: list[dict[str, Any]] | None = None, **common: Any) -> list[RunConfig]:
    return [scene_run(method, limits, duration=DURATION, transient=0.2, **common, **v) for v in VARIANTS]


def test_collision_runs_are_batched() -> None:
    """A scene or a collision limit no longer sends a run to the per-run engine."""
    config = scene_run("qp", [{"type": "collision"}], duration=0.1)
    assert batch_key(config) is not None
    check_batchable([build(config), build(config)])


@pytest.mark.slow
@pytest.mark.parametrize("form", COLLISION_FORMS)
def test_each_collision_form_batches_like_the_per_run_engine(form: str) -> None:
    """`qp` with the collision limit: the rows bind (the plant reaches d_s), the batch equals the runs alone."""
    limit = {"type": "collision", "form": form, "gain": GAINS[form]}
    results = _both_engines(_variants("qp", [limit]))
    closest = min(one.meta["collision"]["min_distance"] for one, _, _ in results)
    assert 0.02 - 1e-3 <= closest < 0.05  # within the influence distance: the limit acted
    assert all(RunStatus.COLLIDED not in flags for _, _, flags in results)


@pytest.mark.slow
def test_a_moving_post_and_the_obstacle_cost_batch_like_the_per_run_engine() -> None:
    """Eq. (10) with `obstacle_distance` beside a post moving at 1 cm/s: placed on the plants and the controllers.

    Two plant steps per period: the post moves before each.
    """
    moving = post(*POST, velocity=[-0.01, 0.0, 0.0])
    configs = [
        scene_run("pseudoinverse", obstacles=[moving], duration=DURATION, transient=0.2, seed=i,
                  **{"outer.cost": "obstacle_distance", "outer.alpha": alpha, "plant.timestep": 5e-4})
        for i, alpha in enumerate((-1.0, -2.0, -3.0, -4.0))
    ]  # fmt: skip
    results = _both_engines(configs)
    distances = [one.meta["collision"]["min_distance"] for one, _, _ in results]
    assert len(set(distances)) == len(distances)  # α changes the motion: four different runs
    # the same runs with the post held still end elsewhere: the batch moved it
    still = simulate_batch([build(c.model_copy(update={"scene": scene_run("pseudoinverse").scene})) for c in configs],
                           DURATION, 1e-3, transient=[0.2] * 4)  # fmt: skip
    assert abs(still[0].meta["collision"]["min_distance"] - distances[0]) > 1e-4


@pytest.mark.slow
def test_the_negative_control_collides_on_both_engines_with_the_same_detail() -> None:
    """Eq. (10) at α = 0 runs into the post: `collided`, with the pair, depth and time, on either engine.

    Four plant steps per period, each audited (the contacts read from each simulation's own data).
    """
    noisy = {"seed": 3, "plant.sensor": {"position_noise_deg": 0.002, "velocity_noise_deg": 0.1}}
    variants = [v for v in VARIANTS if "outer.alpha" not in v] + [noisy]
    configs = [scene_run("pseudoinverse", duration=DURATION, transient=0.2, **{"plant.timestep": 2.5e-4}, **v)
               for v in variants]  # fmt: skip
    results = _both_engines(configs)
    for one, many, flags in results:
        assert RunStatus.COLLIDED in flags
        assert one.meta["collision"]["contact_time"] > 0.0
        assert "link3" in many.meta["collision"]["detail"]


@pytest.mark.slow
def test_a_diverging_run_leaves_an_audited_batch_and_decimation_keeps_each_periods_distance() -> None:
    """K T = 3 diverges at 14 ms on both engines; the others collide as alone, every 7th period recorded."""
    common = {"plant.saturate": False, "trace.every": 7}
    configs = [scene_run("pseudoinverse", duration=DURATION, transient=0.2, **common, **{"outer.K": k})
               for k in (35.0, 3000.0, 35.0, 30.0)]  # fmt: skip
    results = _both_engines(configs)
    one, many, _ = results[1]
    assert many.status is RunStatus.DIVERGED
    assert many.length == one.length == 2
    assert many.meta["collision"]["min_time"] < 0.014  # its audit ends with it
    assert all(RunStatus.COLLIDED in results[i][2] for i in (0, 2, 3))
    assert results[0][1].length == math.ceil(3500 / 7)


#: The state of `qp` with the collision limit at 2.2 s on the circle (link 3 3 cm from the post) [deg].
Q_NEAR_DEG = [368.33740247, 18.92479657, 122.20275424]


def _near_post(method: str, *, far: bool = False, box: bool = False, **settings: Any) -> RunConfig:
    """``method`` with the collision limit (damper) for 0.3 s, from where the circle passes the post at 2.2 s.

    ``far``: from the circle's opposite point instead (IK (15)), the post beyond d_i. ``box``: the
    joint-speed limit first (a box besides the rows).
    """
    start = {"trajectory.start_angle_deg": 180.0} if far else {
        "initial": {"q_deg": Q_NEAR_DEG}, "trajectory.start_angle_deg": 36.0 * 2.2
    }  # fmt: skip
    limits = [{"type": "velocity", "max": 0.5}] * box + [{"type": "collision"}]
    return scene_run(method, limits, duration=0.3, transient=0.05, **start, **settings)


def _spied_batch(configs: list[RunConfig], monkeypatch: pytest.MonkeyPatch) -> tuple[list[Trace], list[Trace], Any]:
    """Each run alone and all in one batch (equal to 1e-12 rad); and the batch's outer loop."""
    import redqp.batched.engine as engine_module

    built: list[Any] = []
    real = engine_module.batch_outer_loop
    monkeypatch.setattr(engine_module, "batch_outer_loop", lambda rs: built.append(real(rs)) or built[-1])
    serial = [build(c).simulate() for c in configs]
    batched = simulate_batch(
        [build(c) for c in configs], configs[0].duration, configs[0].control_period,
        transient=[c.transient for c in configs],
    )  # fmt: skip
    for one, many in zip(serial, batched, strict=True):
        assert many.status is one.status
        assert many.length == one.length
        np.testing.assert_allclose(many["q"], one["q"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(many["qd"], one["qd"], rtol=0, atol=1e-10)
        np.testing.assert_array_equal(many["failed"], one["failed"])
        np.testing.assert_allclose(many["min_distance"], one["min_distance"], rtol=0, atol=1e-12)
    return serial, batched, built[0]


@pytest.mark.parametrize(("method", "box"), [("qp", False), ("qp_soft", False), ("qp_slack", False), ("qp", True)])
def test_binding_and_inactive_collision_rows_in_one_stacked_qp(
    method: str, box: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Beside the post the rows bind on some steps; a run on the far side of the circle has none active.

    The stacked QP then takes the first iterate where no row binds (nor the box, with the speed
    limit) and each binding run's own DAQP on its row (with its inactive rows ``0 · v ≤ +∞``), and
    equals each run alone.
    """
    from redqp.batched.qp import BatchQP

    configs = [
        _near_post(method, box=box),
        _near_post(method, box=box, **{"outer.alpha": -5.0}),
        _near_post(method, box=box, seed=2,
                   **{"plant.sensor": {"position_noise_deg": 0.001, "velocity_noise_deg": 0.05}}),
        _near_post(method, box=box, **{"inner.model": "perturbed",
                                       "inner.perturbation": {"mass": 0.2, "com": 0.2, "random": True}}),
        _near_post(method, box=box, far=True),
    ]  # fmt: skip
    serial, _, outer = _spied_batch(configs, monkeypatch)
    assert isinstance(outer, BatchQP)
    assert outer.stack.n_in == 3
    assert outer.stack.box is box
    counts = {name: by_sim.tolist() for name, by_sim in outer.solved_by.items()}
    assert min(counts["backend"][:4]) > 0, counts  # a row binds beside the post (DAQP on the stack's row)
    assert min(counts["first_iterate"][:4]) > 0, counts  # and on other steps none does
    assert counts["first_iterate"][4] == 300, counts  # beyond d_i: no row
    assert counts["resolver"] == [0] * 5, counts
    assert outer.collision[0].distances.batch is not None  # (a perturbed model: the rows' own pass)
    assert np.nanmin(serial[4]["min_distance"]) > 0.10
    assert np.nanmin(serial[0]["min_distance"]) > 0.02 - 1e-3  # the limit holds the safety distance


def test_the_rows_read_the_controllers_pass_where_it_is_their_own(monkeypatch: pytest.MonkeyPatch) -> None:
    """Runs whose controllers' models are their limits' (no perturbed model): the rows reuse that pass, exactly."""
    configs = [
        _near_post("qp"),
        _near_post("qp", **{"outer.alpha": -5.0}),
        _near_post("qp", seed=2, **{"plant.sensor": {"position_noise_deg": 0.001, "velocity_noise_deg": 0.05}}),
        _near_post("qp", far=True),
    ]
    _, _, outer = _spied_batch(configs, monkeypatch)
    assert outer.collision[0].distances.batch is None
    assert min(outer.solved_by["backend"][:3]) > 0


def test_a_moving_post_drifts_the_stacked_rows_as_each_runs() -> None:
    """`qp` beside a post moving towards the arm at 5 cm/s: the rows' ḋ_o, batched, as each run's limit has it."""
    moving = post(*POST, velocity=[-0.05, -0.05, 0.0])
    configs = [_near_post("qp", obstacles=[moving]), _near_post("qp", obstacles=[moving], **{"outer.alpha": -5.0})]
    serial = [build(c).simulate() for c in configs]
    batched = simulate_batch([build(c) for c in configs], 0.3, configs[0].control_period, transient=[0.05, 0.05])
    for one, many in zip(serial, batched, strict=True):
        np.testing.assert_allclose(many["q"], one["q"], rtol=0, atol=1e-12)
    still = build(_near_post("qp")).simulate()
    assert np.abs(still["q"][-1] - serial[0]["q"][-1]).max() > 1e-4  # the post's motion changed the run


def test_the_batched_rows_are_each_runs_limit_rows() -> None:
    """BatchCollisionRows at B states equals CollisionLimit.rows of each run: its rows where near, inert rows else."""
    from redqp.batched.collision import BatchCollisionRows

    setups = [build(_near_post("qp")) for _ in range(3)]
    q = np.array([setups[0].q0, setups[0].q0 + np.radians([0.0, -4.0, 6.0]), build(_near_post("qp", far=True)).q0])
    limits = [s.resolver.limits.limits[0] for s in setups]
    rows = BatchCollisionRows(limits, [s.robot for s in setups])  # type: ignore[arg-type]
    g, h = rows.evaluate(q, np.arange(3), 1e-3)
    active = 0
    for i, (limit, setup) in enumerate(zip(limits, setups, strict=True)):
        own = limit.rows(setup.robot, q[i], 1e-3)  # type: ignore[attr-defined]
        near = np.isfinite(h[i])
        assert not near.any() if own is None else near.sum() == len(own[1])
        assert np.all(g[i][~near] == 0.0)
        if own is not None:
            active += len(own[1])
            np.testing.assert_allclose(g[i][near], own[0], rtol=0, atol=1e-15)
            np.testing.assert_array_equal(h[i][near], own[1])
    assert active >= 2  # (the states beside the post have rows)
    assert not np.isfinite(h[2]).any()  # far from the post


def test_runs_stack_their_collision_rows_only_with_equal_limits() -> None:
    """Equal collision limits (in value) stack; another safety distance, or another kind of rows, does not."""
    from redqp.batched.qp import stackable
    from redqp.resolvers.qp.collision import CollisionLimit
    from redqp.resolvers.qp.limits import VelocityLimit
    from redqp.resolvers.qp.resolver import QPResolver

    robot = build(_near_post("qp")).robot

    def resolver(*limits: Any) -> QPResolver:
        return QPResolver(robot, formulation="qp", limits=list(limits), solver="daqp", control_period=1e-3)

    assert stackable([resolver(CollisionLimit()), resolver(CollisionLimit(where="outer.limits[0]"))])
    assert stackable([resolver(VelocityLimit(1.0), CollisionLimit()), resolver(VelocityLimit(1.0), CollisionLimit())])
    assert not stackable([resolver(CollisionLimit()), resolver(CollisionLimit(distance=0.03))])
    assert not stackable([resolver(CollisionLimit()), resolver(CollisionLimit(form="cbf", gain=20.0))])
