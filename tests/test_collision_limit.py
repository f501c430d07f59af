"""The collision limit of the QP outer loops, its three forms, mink's limit on the same pairs, on the audited plant."""

from __future__ import annotations

from pathlib import Path

import mink
import mujoco
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from collision_scenes import POST, Q0_DEG, post, scene_run
from redqp.bench.collision import collision_values, measure_collision
from redqp.bench.rows import Rows, label_of
from redqp.cli import main
from redqp.compose.build import build
from redqp.config.comparison import load_plan
from redqp.config.schema import FixedConfig
from redqp.costs.obstacle_distance import ObstacleDistance
from redqp.errors import InputError
from redqp.resolvers.mink_peer import MinkResolver
from redqp.resolvers.qp import QPInputs, QPResolver, VelocityLimit, fallback_velocity
from redqp.resolvers.qp.collision import CollisionLimit
from redqp.results.metrics import compute_metrics, judge
from redqp.results.traces import load_trace
from redqp.robots.paper_arm import paper_arm
from redqp.robots.scene import Obstacle, Scene, add_scene
from redqp.simulation.trace import Trace
from redqp.status import RunStatus
from redqp.trajectories.base import TrajectorySample

#: Where links 2 and 3 are 8.3 and 3.1 cm from the post, inside the default influence distance (0.10 m) [deg].
NEAR_DEG = (367.38, 18.02, 121.65)
OBSTACLES = Path(__file__).resolve().parents[1] / "comparisons" / "obstacles" / "comparison.yaml"
DT = 1e-3


def _near(limit: CollisionLimit, obstacles: list[dict] | None = None) -> tuple[object, np.ndarray]:
    """The robot of the post scene (controllers' model) and a configuration near the post."""
    setup = build(scene_run("qp", [{"type": "collision"}], obstacles=obstacles, duration=1.0))
    robot = setup.robot
    limit.bind(robot)
    return robot, np.radians(NEAR_DEG)


def _distances(limit: CollisionLimit, robot: object, q: np.ndarray) -> np.ndarray:
    limit.evaluate(robot, q, np.zeros(3), DT)  # type: ignore[arg-type]
    return limit.last_distance.copy()


def _post_moved_toward(gap: float) -> list[dict]:
    """The post moved along the normal of its closest pair so that pair's distance at NEAR_DEG is ``gap`` [m]."""
    limit = CollisionLimit()
    robot, q = _near(limit)
    d = _distances(limit, robot, q)
    closest = int(np.argmin(d))
    normal = limit._state(robot).distances.normal[closest]  # grows when the post (geom 2) moves along it
    shift = float(d[closest]) - gap
    x, y, r = POST
    return [post(x - shift * normal[0], y - shift * normal[1], r)]


@pytest.mark.parametrize(
    ("form", "gain", "rate"),
    [
        ("damper", 0.5, lambda gap: 0.5 * gap / (0.10 - 0.02)),  # ξ (d − d_s)/(d_i − d_s) [m/s]
        ("discrete_cbf", 0.02, lambda gap: 0.02 * gap / DT),  # γ (d − d_s)/T
        ("cbf", 10.0, lambda gap: 10.0 * gap),  # γ (d − d_s) [1/s]
    ],
)
def test_each_form_bounds_how_fast_the_distance_may_close(form, gain, rate) -> None:
    """On each row's boundary the distance closes at exactly r(d) (finite differences of d along that v)."""
    limit = CollisionLimit(distance=0.02, influence=0.10, form=form, gain=gain)
    robot, q = _near(limit)
    bounds = limit.evaluate(robot, q, np.zeros(3), DT)
    d = limit.last_distance.copy()
    near = np.flatnonzero(d < 0.10)
    assert near.size == 2
    assert bounds.G is not None
    assert bounds.h is not None
    eps = 1e-6
    for row, pair in enumerate(near):
        expected = rate(d[pair] - 0.02)
        assert bounds.h[row] == pytest.approx(expected, rel=1e-12)
        g = bounds.G[row]
        boundary = g * bounds.h[row] / (g @ g)  # G v = h: the fastest approach the row allows
        rate_fd = (_distances(limit, robot, q + eps * boundary)[pair] - d[pair]) / eps
        assert rate_fd == pytest.approx(-expected, rel=1e-4)  # ḋ = −r(d)


def test_pairs_beyond_the_influence_distance_leave_the_velocity_free() -> None:
    limit = CollisionLimit(distance=0.01, influence=0.03)
    robot, q = _near(limit)
    bounds = limit.evaluate(robot, q, np.zeros(3), DT)
    assert np.all(limit.last_distance == 0.03)  # beyond the cutoff: reported at it (link 3 is 3.1 cm away)
    assert bounds.G is None
    assert np.all(np.isinf(bounds.lb))
    assert np.all(np.isinf(bounds.ub))


@pytest.mark.parametrize("gap", [0.005, -0.004])
def test_inside_the_safety_distance_the_row_requires_separation(gap: float) -> None:
    """D < d_s = 2 cm (5 mm, and 4 mm of penetration): h < 0, so standing still (v = 0) breaks the row."""
    limit = CollisionLimit(distance=0.02)
    robot, q = _near(limit, _post_moved_toward(gap))
    bounds = limit.evaluate(robot, q, np.zeros(3), DT)
    closest = int(np.argmin(limit.last_distance))
    assert limit.last_distance[closest] == pytest.approx(gap, abs=1e-6)
    row = int(np.count_nonzero(limit.last_distance[:closest] < 0.10))
    assert bounds.h is not None
    assert bounds.h[row] == pytest.approx(1.0 * (gap - 0.02) / 0.08, rel=1e-9)


def test_a_row_without_gradient_never_demands_separation() -> None:
    """A sphere on joint 1's axis overlapping link 1: no joint changes that distance, so the row asks only h ≥ 0."""
    robot = paper_arm()
    robot = robot.rebuilt(lambda spec: add_scene(spec, [Obstacle("ball", "sphere", (0.0, 0.0, 0.0), (0.03,))],
                                                  links_collide=True))  # fmt: skip
    limit = CollisionLimit(pairs=[["link1", "ball"]], distance=0.02)
    bounds = limit.evaluate(robot, np.radians([300.0, 20.0, 30.0]), np.zeros(3), DT)
    assert limit.last_distance[0] < 0.0
    assert bounds.G is not None
    assert bounds.h is not None
    assert np.abs(bounds.G).max() < 1e-12
    assert bounds.h[0] == 0.0  # raised from −ξ (d_s − d)/(d_i − d_s) < 0, which no v could meet


def test_a_moving_obstacle_enters_the_bound_with_its_rate() -> None:
    """h(moving) − h(fixed) = ḋ_o, the rate at which the obstacle alone changes d (finite difference in time)."""
    velocity = [-0.2, -0.1, 0.0]
    fixed, moving = CollisionLimit(distance=0.02), CollisionLimit(distance=0.02)
    robot_f, q = _near(fixed)
    robot_m, _ = _near(moving, [post(*POST, velocity=velocity)])
    scene = robot_m.scene
    assert isinstance(scene, Scene)
    assert scene.moving
    scene.place(robot_m.data, 0.0)
    h_fixed = fixed.evaluate(robot_f, q, np.zeros(3), DT).h
    h_moving = moving.evaluate(robot_m, q, np.zeros(3), DT).h
    d0 = moving.last_distance.copy()
    eps = 1e-6
    scene.place(robot_m.data, eps)
    drift = (_distances(moving, robot_m, q) - d0) / eps
    near = d0 < 0.10
    assert h_fixed is not None
    assert h_moving is not None
    assert near.sum() == 2
    assert np.all(drift[near] < -0.02)  # the post moves toward links 2 and 3
    np.testing.assert_allclose(h_moving - h_fixed, drift[near], rtol=1e-4)


def test_the_qp_resolver_resolves_the_pairs_when_it_is_built() -> None:
    robot = build(scene_run("qp", duration=1.0)).robot
    with pytest.raises(InputError, match=r"^outer\.limits\[2\]\.pairs\[0\]\[1\]: 'shelf' is not a group"):
        QPResolver(robot, limits=[CollisionLimit(pairs=[["robot", "shelf"]], where="outer.limits[2]")])


def test_a_pair_of_plant_exclude_contacts_is_neither_constrained_nor_in_the_cost() -> None:
    """Excluding link 3 – post (3.1 cm away at NEAR_DEG) leaves only link 2's row and barrier term."""
    q = np.radians(NEAR_DEG)
    found = []
    for exclude in ([], [["link3", "post"]]):
        setup = build(scene_run("qp", [{"type": "collision"}], duration=1.0, **{"plant.exclude_contacts": exclude}))
        assert isinstance(setup.resolver, QPResolver)
        (limit,) = [lim for lim in setup.resolver.limits if isinstance(lim, CollisionLimit)]
        bounds = limit.evaluate(setup.robot, q, np.zeros(3), DT)
        assert bounds.G is not None
        distance = dict(zip([pair.label for pair in limit.geom_pairs(setup.robot)], limit.last_distance, strict=True))
        found.append((distance, bounds.G.shape[0], ObstacleDistance().value(setup.robot, q)))
    (every, rows_every, cost_every), (kept, rows_kept, cost_kept) = found
    assert set(kept) == set(every) - {"link3/#0 – post"}
    assert (rows_every, rows_kept) == (2, 1)
    barrier = {label: (1.0 - d / 0.10) ** 3 for label, d in every.items() if d < 0.10}
    assert cost_kept == pytest.approx(barrier["link2/#0 – post"], rel=1e-12)
    assert cost_every == pytest.approx(sum(barrier.values()), rel=1e-12)


def test_mink_gets_its_own_limit_on_the_same_pairs_distances_and_gain() -> None:
    setup = build(scene_run("mink", [{"type": "collision", "distance": 0.03, "influence": 0.12, "gain": 0.5}]))
    resolver = setup.resolver
    assert isinstance(resolver, MinkResolver)
    (limit,) = [lim for lim in resolver.limits if isinstance(lim, mink.CollisionAvoidanceLimit)]
    ours = CollisionLimit(distance=0.03, influence=0.12, form="discrete_cbf", gain=0.5)
    pairs = {(p.geom1, p.geom2) for p in ours.geom_pairs(setup.robot)}
    assert len(pairs) == 3  # the three links against the post
    # mink's own filter drops link 1 – post: it takes any body welded to the world (the post) for
    # link 1's parent, since link 1 hangs from the world; the other pairs are the same
    link1 = mujoco.mj_name2id(setup.robot.mj_model, mujoco.mjtObj.mjOBJ_BODY, "link1")
    dropped = {p for p in pairs if setup.robot.mj_model.geom_bodyid[p[0]] == link1}
    assert len(dropped) == 1
    assert set(limit.geom_id_pairs) == pairs - dropped
    assert resolver.collision_pairs_dropped == ("link1/#0 – post",)
    assert limit.minimum_distance_from_collisions == 0.03
    assert limit.collision_detection_distance == 0.12
    assert limit.gain == 0.5


# -- bad input: one line with the key path, exit 2 --------------------------------------------------

RUN = """\
trajectory: {type: circle, center: [0.3, 0.25], radius: 0.1, period: 10}
initial: {q_deg: [350, 20, 120]}
duration: 2
scene: {obstacles: [{name: post, type: sphere, pos: [0.55, 0.3, 0], radius: 0.03}]}
"""
BAD = {
    "outer: {method: qp, limits: [{type: collision, distance: -0.01}]}": (
        "outer.limits[0].distance: -0.01 is out of range; allowed: a number >= 0 or null"
    ),
    "outer: {method: qp, limits: [{type: collision, distance: 0.1, influence: 0.1}]}": (
        "outer.limits[0].influence: 0.1 m is not larger than distance (0.1 m); allowed: influence > distance >= 0"
    ),
    "outer: {method: qp_soft, limits: [{type: collision, form: barrier}]}": (
        "outer.limits[0].form: 'barrier' is not allowed; allowed: damper, discrete_cbf, cbf or null"
    ),
    "outer: {limits: [{type: collision}]}": (
        "outer.limits: method 'pseudoinverse' does not use limits; allowed: limits only with the QP methods qp, "
        "qp_soft, qp_slack, qp_hierarchy and mink"
    ),
    "outer: {method: qp, limits: [{type: position}, {type: collision, pairs: [[robot, shelf]]}]}": (
        "outer.limits[1].pairs[0][1]: 'shelf' is not a group, body or geom of the model; allowed: ['robot', "
        "'obstacles'], a body of ['link1', 'link2', 'link3', 'post'] or a geom of ['base', 'post']"
    ),
    "outer: {method: qp, limits: [{type: collision, form: discrete_cbf, gain: 2}]}": (
        "outer.limits[0].gain: 2 is above 1 for form discrete_cbf; allowed: (0, 1]"
    ),
    "outer: {method: mink, limits: [{type: collision, form: damper}]}": (
        "outer.limits[0].form: mink's CollisionAvoidanceLimit has its own form, not 'damper'; allowed: "
        "discrete_cbf or no form with mink"
    ),
    "outer: {cost: {name: obstacle_distance, params: {pairs: [[robot, shelf]]}}, alpha: -1}": (
        "outer.cost.params: obstacle_distance: pairs[0][1]: 'shelf' is not a group, body or geom of the model; "
        "allowed: ['robot', 'obstacles'], a body of ['link1', 'link2', 'link3', 'post'] or a geom of ['base', 'post']"
    ),
    "outer: {cost: {name: obstacle_distance, params: {influence: 0}}, alpha: -1}": (
        "outer.cost.params: obstacle_distance: influence must be finite and > 0 [m], got 0.0"
    ),
}


@pytest.mark.parametrize("outer", sorted(BAD))
def test_bad_collision_settings_are_one_line_with_the_key_path(
    outer: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "run.yaml"
    path.write_text(RUN + outer + "\n")
    assert main(["validate", str(path)]) == 2
    assert capsys.readouterr().err == f"error: {path}: {BAD[outer]}\n"


# -- on the plant ---------------------------------------------------------------------------------


def _judged(config, setup=None) -> tuple[Trace, frozenset[RunStatus], float]:
    """Run ``config`` (on ``setup`` when given, its build) and judge it as ``redqp run`` does."""
    trace = (setup or build(config)).simulate()
    metrics = compute_metrics(trace, config.transient)
    flags, _ = judge(metrics, config, trace.status, trace.detail, trace.meta.get("collision"))
    return trace, flags, metrics.min_distance


@pytest.mark.slow
def test_each_form_keeps_the_plant_clear_of_a_post_the_pseudoinverse_hits() -> None:
    """Negative control: eq. (10) hits the post (collided); `qp` with each form stays ≥ d_s − 1 mm, tracking."""
    _, flags, min_distance = _judged(scene_run("pseudoinverse", duration=6.0))
    assert RunStatus.COLLIDED in flags
    assert min_distance < -5e-4
    for form, gain in (("damper", 1.0), ("discrete_cbf", 0.02), ("cbf", 20.0)):
        limit = {"type": "collision", "distance": 0.02, "influence": 0.10, "form": form, "gain": gain}
        trace, flags, min_distance = _judged(scene_run("qp", [limit], duration=6.0))
        assert min_distance >= 0.02 - 1e-3, form
        assert not flags, (form, flags)
        assert trace["failed"].sum() == 0


@pytest.mark.slow
@pytest.mark.parametrize("method", ["qp_soft", "qp_slack", "qp_hierarchy", "mink"])
def test_every_method_with_the_collision_limit_keeps_the_plant_clear(method: str) -> None:
    _, flags, min_distance = _judged(scene_run(method, [{"type": "collision", "gain": 0.85}], duration=6.0))
    assert min_distance >= 0.02 - 1e-3
    assert not flags


@pytest.mark.slow
def test_the_gen3_shelf_scene_collides_without_the_limit_and_stays_clear_with_it() -> None:
    """comparisons/obstacles, scene shelf: eq. (10) touches the box and the ball; `qp` keeps ≥ d_s − 1 mm.

    The self pairs are audited in both runs (``metrics.self_collision``) and constrained in the
    second (its limit on ``[robot, robot]``).
    """
    runs = {run.name: run.config for run in load_plan(OBSTACLES).runs if run.config.experiment == "shelf"}
    trace, flags, min_distance = _judged(runs["shelf/outer=pseudoinverse"])
    assert RunStatus.COLLIDED in flags
    assert min_distance < -5e-4
    audit = trace.meta["collision"]
    assert audit["min_pair"] == "half_arm_2_link/#0 – ball"
    assert "contact forearm_link/#0 – box" in audit["detail"]
    assert any(" – spherical_wrist_2_link" in pair and "forearm_link" in pair for pair in audit["pairs"])
    config = runs["shelf/outer=qp_damper"]
    assert [lim.pairs for lim in config.outer.limits] == [None, [("robot", "robot")]]
    trace, flags, min_distance = _judged(config)
    assert min_distance >= 0.02 - 1e-3
    assert not flags
    assert trace["failed"].sum() == 0


@pytest.mark.slow
def test_a_start_inside_the_safety_distance_separates() -> None:
    """The post 5 mm from link 3 at the start (d_s = 2 cm), regulating there: the self-motion backs off to d_s."""
    config = scene_run("qp", [{"type": "collision"}], obstacles=_post_moved_toward(0.005), duration=1.0,
                       initial={"q_deg": list(NEAR_DEG)}, transient=0.5)  # fmt: skip
    point = build(config).robot.position(np.radians(NEAR_DEG)).tolist()
    config = config.model_copy(update={"trajectory": FixedConfig(type="fixed", point=point)})
    trace, flags, min_distance = _judged(config)
    assert min_distance == pytest.approx(0.005, abs=5e-4)  # at the start
    assert trace["min_distance"][-1] >= 0.02 - 1e-3  # separated
    assert not flags  # with the task held


@pytest.mark.slow
def test_a_target_behind_the_post_is_lost_tracking_not_collided() -> None:
    """The reference runs through the post: `qp` falls back under the rows, the plant stays clear, tracking is lost.

    A speed limit keeps the displacement per period below d_i − d_s (the rows are the linearisation
    at the measured state: a pair that crosses the influence zone within a period is not caught).
    """
    limits = [{"type": "velocity", "max": 2.0}, {"type": "collision"}]
    config = scene_run("qp", limits, obstacles=[post(0.30, 0.25, 0.03)], duration=2.0, transient=0.1,
                       trajectory={"type": "line", "end": [0.20, 0.25], "duration": 1.5},
                       initial={"q_deg": Q0_DEG})  # fmt: skip
    trace, flags, min_distance = _judged(config)
    assert min_distance >= 0.02 - 1e-3
    assert RunStatus.COLLIDED not in flags
    assert RunStatus.LOST_TRACKING in flags
    assert trace["failed"].sum() > 100  # counted: the strict task could not be met
    _, flags, _ = _judged(config.model_copy(update={"outer": config.outer.model_copy(update={"limits": []})}))
    assert RunStatus.COLLIDED in flags  # negative control


@pytest.mark.slow
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    x=st.floats(0.0, 0.7), y=st.floats(-0.2, 0.5), radius=st.floats(0.01, 0.08),
    tx=st.floats(0.2, 0.55), ty=st.floats(0.05, 0.4),
)  # fmt: skip
def test_random_spheres_and_targets_never_collide_silently(x, y, radius, tx, ty) -> None:
    """A sphere anywhere, a target anywhere: either the plant stays clear (≥ d_s − 1 mm), or the status says so."""
    ball = {"name": "ball", "type": "sphere", "pos": [x, y, 0.0], "radius": radius}
    config = scene_run("qp_soft", [{"type": "velocity", "max": 3.0}, {"type": "collision"}], obstacles=[ball],
                       duration=1.0, transient=0.5, initial={"q_deg": Q0_DEG},
                       trajectory={"type": "line", "end": [tx, ty], "duration": 0.5})  # fmt: skip
    try:
        setup = build(config)
    except InputError as exc:  # refused before it runs: the one way a sphere may not be used
        overlap = "overlaps the robot at the start" in str(exc)
        if not overlap:
            raise
        assume(False)
        return
    assume(_distances(CollisionLimit(), setup.robot, setup.q0).min() > 0.02)  # starts outside d_s
    trace, flags, min_distance = _judged(config, setup)
    audit = trace.meta["collision"]
    if min_distance < -config.metrics.penetration_tolerance or audit["contact_time"] > 0.0:
        assert RunStatus.COLLIDED in flags
    assert min_distance >= 0.02 - 1e-3 or flags


@pytest.mark.slow
def test_collision_runs_give_the_same_traces_on_either_engine(tmp_path: Path) -> None:
    comparison = {
        "name": "engines",
        "experiments": {"post": {"config": "run.yaml"}},
        "grid": {"outer.limits": {f: [{"type": "collision", "form": f, "gain": g}]
                                  for f, g in (("damper", 1.0), ("discrete_cbf", 0.02), ("cbf", 20.0))},
                 "outer.method": ["qp", "qp_soft"]},
    }  # fmt: skip
    run_config = scene_run("qp", duration=0.5, transient=0.2).model_dump(mode="json")
    (tmp_path / "run.yaml").write_text(yaml.safe_dump(run_config))
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(comparison))
    traces = {}
    for engine in ("batched", "serial"):
        out = tmp_path / engine
        assert main(["run", str(tmp_path / "c.yaml"), "--out", str(out), "--engine", engine, "--no-report"]) == 0
        traces[engine] = {p.name: load_trace(p) for p in sorted((out / "traces").glob("*.npz"))}
    assert len(traces["serial"]) == 6
    assert traces["serial"].keys() == traces["batched"].keys()
    for name, one in traces["serial"].items():
        np.testing.assert_allclose(traces["batched"][name]["q"], one["q"], rtol=0, atol=1e-9)


def test_the_bench_times_each_form_beside_minks_limit_on_the_same_pairs() -> None:
    rows = Rows()
    measure_collision(rows, steps=20, rounds=2, block=5)
    values, what = collision_values(rows)
    labels = {label_of(row) for row in rows.rows if row["kind"] == "collision_limit"}
    assert labels == {"collision/damper", "collision/discrete_cbf", "collision/cbf", "mink"}
    assert {row["pairs"] for row in rows.rows} == {3}
    for key in ("collision_limit_us", "mink_collision_limit_us"):
        assert 0.0 < values[key] < 1e5
        assert "3 pairs" in what[key]


def test_the_strict_qp_falls_back_under_the_collision_rows() -> None:
    """A task the speed bound forbids: the fallback tracks as well as the limits allow and keeps the rows.

    The plain fallback (damped least squares clipped to the box) would cross a row here.
    """
    robot, q = _near(CollisionLimit())
    resolver = QPResolver(robot, "qp", limits=[VelocityLimit(0.5), CollisionLimit(distance=0.02)], control_period=DT)
    state = robot.kinematics(q)
    u = np.array([3.0, 3.0])
    step = resolver.resolve(state, TrajectorySample(0.0, state.x, u), np.zeros(3))
    bounds = resolver.limits.evaluate(robot, q, np.zeros(3), DT)
    assert bounds.G is not None
    assert bounds.h is not None
    assert step.failed
    assert step.status == "fallback:no_solution"
    assert (bounds.G @ step.v - bounds.h).max() <= 1e-9
    assert np.abs(step.v).max() <= 0.5 + 1e-9
    plain = fallback_velocity(QPInputs(state.jacobian, u, np.zeros(3), bounds), resolver.fallback_damping)
    assert (bounds.G @ plain - bounds.h).max() > 0.01


@pytest.mark.slow
def test_the_arm_backs_away_from_a_ball_moving_toward_it() -> None:
    """A ball approaches link 2 at 5 cm/s, the tool holds still: `qp` keeps d_s by the self-motion; eq. (10) is hit."""
    mid, normal = np.array([0.4675, 0.0025]), np.array([-0.163, 0.987])  # link 2's middle and normal at q0
    start = mid - normal * (0.02 + 0.03 + 0.07)  # 7 cm below link 2
    ball = {"name": "ball", "type": "sphere", "pos": [*start, 0.0], "radius": 0.03, "velocity": [*(0.05 * normal), 0]}
    config = scene_run("qp", [{"type": "collision"}], obstacles=[ball], duration=1.6, transient=0.5,
                       initial={"q_deg": Q0_DEG}, trajectory={"type": "fixed", "point": [0.4, 0.25]})  # fmt: skip
    trace, flags, min_distance = _judged(config)
    assert min_distance >= 0.02 - 1e-3
    assert not flags
    assert np.ptp(trace["q"][:, 0]) > np.radians(5.0)  # it moved out of the way
    _, flags, _ = _judged(
        config.model_copy(update={"outer": config.outer.model_copy(update={"method": "pseudoinverse", "limits": []})})
    )
    assert RunStatus.COLLIDED in flags


def test_mink_sees_a_moving_obstacle_where_the_control_loop_put_it() -> None:
    ball = post(*POST, velocity=[-0.2, -0.1, 0.0])
    setup = build(scene_run("mink", [{"type": "collision"}], obstacles=[ball], duration=1.0))
    resolver, robot = setup.resolver, setup.robot
    assert isinstance(resolver, MinkResolver)
    assert robot.scene is not None
    robot.scene.place(robot.data, 0.5)  # as ControlLoop.step does at t = 0.5 s
    state = robot.kinematics(setup.q0)
    resolver.resolve(state, TrajectorySample(0.5, state.x, np.zeros(2)), np.zeros(3))
    moved = np.array(POST[:2]) + 0.5 * np.array([-0.2, -0.1])
    np.testing.assert_allclose(resolver.configuration.data.mocap_pos[0, :2], moved, atol=1e-12)
