"""Scenes on the plant, the collision audit at every integration step, and contacts at the start."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import mujoco
import mujoco.batch
import numpy as np
import pytest
import yaml

from collision_scenes import scene_run
from redqp.collision.audit import BatchAudit
from redqp.compose.build import build, run
from redqp.compose.checks import check_contacts, check_watched
from redqp.config.loader import load_run_config
from redqp.config.schema import RunConfig
from redqp.errors import ConfigError, InputError
from redqp.execution.batched import batch_key
from redqp.results.metrics import compute_metrics, judge
from redqp.status import RunStatus

CONFIGS = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments"
JOINT_LIMITS = yaml.safe_load((CONFIGS / "paper_joint_limits.yaml").read_text())
#: On the paper's circle a quarter turn in (t = 2.5 s), clear of the arm at the start.
BALL = {"name": "ball", "type": "sphere", "pos": [0.30, 0.35, 0.0], "radius": 0.02}


def _paper(**settings: Any) -> RunConfig:
    data = copy.deepcopy(JOINT_LIMITS) | {"duration": 3.0}
    data.update(settings)
    return RunConfig.model_validate(data)


def _judged(config: RunConfig) -> tuple[Any, Any, frozenset[RunStatus], str]:
    trace = run(config)
    metrics = compute_metrics(trace, config.transient)
    flags, detail = judge(metrics, config, trace.status, trace.detail, trace.meta.get("collision"))
    return trace, metrics, flags, detail


def test_a_run_through_an_obstacle_collides_and_says_where() -> None:
    trace, metrics, flags, detail = _judged(_paper(scene={"obstacles": [BALL]}))
    # the ball is physical: its contact stops the tool (penetrating by MuJoCo's soft-contact
    # millimetre), which then loses the circle
    assert RunStatus.COLLIDED in flags
    assert RunStatus.LOST_TRACKING in flags
    assert -5e-3 < metrics.min_distance < -5e-4
    assert 0.1 < metrics.contact_time < 3.0
    assert "ball" in detail
    assert "link3" in detail
    t_hit = trace.meta["collision"]["min_time"]
    assert 2.0 < t_hit < 3.0
    assert f"t = {t_hit:.3f} s" in detail
    # the trace keeps the per-period minimum: its smallest is the run's, each row is one of the run's
    per_period = trace["min_distance"]
    assert not np.isnan(per_period).any()
    assert per_period.min() == metrics.min_distance
    assert per_period[0] > 0.1


def test_the_same_run_without_a_scene_is_not_audited() -> None:
    config = _paper(duration=0.2)
    setup = build(config)
    assert setup.plant.audit is None
    assert setup.scene is None
    trace, metrics, _, _ = _judged(config)
    assert math.isnan(metrics.min_distance)
    assert math.isnan(metrics.contact_time)
    assert np.isnan(trace["min_distance"]).all()
    assert "collision" not in trace.meta
    assert batch_key(config) is not None
    audited = _paper(scene={"obstacles": [BALL]})
    assert batch_key(audited) not in (None, batch_key(config))  # batched, with runs of the same scene


def test_a_clear_obstacle_leaves_the_run_ok_with_its_distance() -> None:
    far = {"name": "far", "type": "box", "pos": [0.0, -0.5, 0.0], "size": [0.05, 0.05, 0.05]}
    trace, metrics, flags, _ = _judged(_paper(duration=0.5, scene={"obstacles": [far]}))
    assert flags == frozenset()
    assert metrics.contact_time == 0.0
    # at the start the arm is at its closest: link1 runs from the origin down-right towards the box
    setup = build(_paper(duration=0.5, scene={"obstacles": [far]}))
    model = setup.plant.model
    data = mujoco.MjData(model)
    data.qpos[:] = setup.q0
    mujoco.mj_forward(model, data)
    box = model.geom("far").id
    geoms = [g for g in range(model.ngeom) if g != box and model.geom_bodyid[g] > 0 and model.geom_contype[g]]  # links
    start = min(mujoco.mj_geomDistance(model, data, box, g, 10.0, None) for g in geoms)
    assert trace["min_distance"][0] == pytest.approx(start, abs=1e-3)
    assert metrics.min_distance <= trace["min_distance"][0]


def test_moving_obstacles_move_on_the_plant_and_in_the_controllers_model() -> None:
    mover = {"name": "mover", "type": "capsule", "fromto": [0.6, 0.6, -0.1, 0.6, 0.6, 0.1], "radius": 0.02}
    mover["velocity"] = [0.0, -0.05, 0.0]
    config = _paper(duration=0.1, scene={"obstacles": [mover]})
    setup = build(config)
    assert setup.scene is not None
    # the capsule lies along its fromto: centre ± half-length along the geom's z axis
    model = setup.plant.model
    start = mujoco.MjData(model)
    mujoco.mj_kinematics(model, start)
    g = model.geom("mover").id
    axis = start.geom_xmat[g].reshape(3, 3)[:, 2] * model.geom_size[g][1]
    ends = np.concatenate([start.geom_xpos[g] - axis, start.geom_xpos[g] + axis])
    assert ends == pytest.approx(mover["fromto"], abs=1e-12)
    assert model.geom_size[g][0] == 0.02
    setup.simulate()
    data = setup.plant.data
    # the last integration step started at t - Δt, where the obstacle was placed
    t_last = data.time - setup.plant.timestep
    assert data.mocap_pos[0] == pytest.approx([0.6, 0.6 - 0.05 * t_last, 0.0], abs=1e-12)
    setup.scene.place(setup.robot.data, 2.0)
    assert setup.robot.data.mocap_pos[0] == pytest.approx([0.6, 0.5, 0.0])
    velocity = setup.scene.body_velocity()
    assert velocity[setup.robot.mj_model.body("mover").id] == pytest.approx([0.0, -0.05, 0.0])
    assert np.count_nonzero(velocity) == 1


def test_an_obstacle_overlapping_the_start_is_an_error() -> None:
    # centred on the tool point, where the last link's capsule (radius 0.02 m) ends: 50 mm deep
    on_tool = {"name": "tool", "type": "sphere", "pos": [0.40, 0.25, 0.0], "radius": 0.03}
    with pytest.raises(InputError) as info:
        build(_paper(scene={"obstacles": [BALL, on_tool]}))
    assert str(info.value).startswith(
        "scene.obstacles[1]: obstacle 'tool' overlaps the robot at the start (link3/#0 – tool: 50 mm deep)"
    )


@pytest.mark.parametrize(
    ("obstacle", "match"),
    [
        ({"name": "a", "type": "sphere", "pos": [0, 0, 1]}, r"scene\.obstacles\[0\].*a sphere obstacle needs radius"),
        (
            {"name": "a", "type": "box", "pos": [0, 0, 1], "size": [1, 1, 1], "fromto": [0, 0, 0, 1, 1, 1]},
            r"a box obstacle takes no fromto",
        ),
        ({"name": "a", "type": "capsule", "fromto": [0, 0, 0, 0, 0, 0], "radius": 0.1}, r"two distinct points"),
        ({"name": "a", "type": "cone", "pos": [0, 0, 1]}, r"scene\.obstacles\[0\]\.type"),
    ],
)
def test_bad_obstacles_are_one_line_errors(tmp_path: Path, obstacle: dict[str, Any], match: str) -> None:
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(copy.deepcopy(JOINT_LIMITS) | {"scene": {"obstacles": [obstacle]}}))
    with pytest.raises(ConfigError, match=match) as info:
        load_run_config(path)
    assert "\n" not in str(info.value)


def test_obstacle_names_are_unique(tmp_path: Path) -> None:
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(copy.deepcopy(JOINT_LIMITS) | {"scene": {"obstacles": [BALL, BALL]}}))
    with pytest.raises(ConfigError, match=r"scene\.obstacles: .*'ball' repeats"):
        load_run_config(path)
    taken = BALL | {"name": "link2"}
    with pytest.raises(InputError, match=r"^scene\.obstacles\[0\]\.name: 'link2' is already a body"):
        build(_paper(scene={"obstacles": [taken]}))


#: A fixed base whose box reaches 1 cm into the first link's capsule, as in a stock URDF, and
#: three hinges.
OVERLAP_XML = """
<mujoco>
  <worldbody>
    <body name="base_link">
      <geom type="box" size="0.05 0.05 0.06" pos="0 0 0.0"/>
      <body name="link_a" pos="0 0 0.05">
        <joint name="ja" axis="0 0 1" range="-3 3"/>
        <geom type="capsule" fromto="0 0 0.02 0 0 0.3" size="0.03" mass="1"/>
        <body name="link_b" pos="0 0 0.3">
          <joint name="jb" axis="0 1 0" range="-2 2"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.025" mass="1"/>
          <body name="link_c" pos="0.3 0 0">
            <joint name="jc" axis="0 1 0" range="-2 2"/>
            <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.02" mass="0.5"/>
            <site name="ee" pos="0.2 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _overlap(tmp_path: Path, **settings: Any) -> RunConfig:
    (tmp_path / "overlap.xml").write_text(OVERLAP_XML)
    data: dict[str, Any] = {
        "robot": {"mjcf": str(tmp_path / "overlap.xml"), "task": "position", "site": "ee"},
        "initial": {"q_deg": [0.0, 30.0, 60.0]},
        "trajectory": {"type": "line", "end": [0.3, 0.05, 0.1], "duration": 1.0},
        "duration": 0.5,
        "transient": 0.1,
        "control_period": 0.002,
    }
    data.update(settings)
    return RunConfig.model_validate(data)


def test_a_contact_at_the_start_is_a_warning_with_the_fix(tmp_path: Path) -> None:
    setup = build(_overlap(tmp_path))
    findings = check_contacts(setup)
    assert len(findings) == 1
    finding = findings[0]
    assert finding.level == "warn"
    assert finding.key == "plant.exclude_contacts"
    # the box's top face at z = 0.06, the capsule's bottom cap at 0.05 + 0.02 − 0.03 = 0.04: 20 mm
    assert "bodies 'base_link' and 'link_a' overlap by 20 mm" in finding.message
    assert "no collision constraint watches" in finding.message
    assert "plant.exclude_contacts: [[base_link, link_a]]" in finding.message
    fixed = build(_overlap(tmp_path, plant={"exclude_contacts": [["base_link", "link_a"]]}))
    assert check_contacts(fixed) == []
    fixed.plant.reset(fixed.q0)
    assert fixed.plant.data.ncon == 0
    assert setup.plant.data.ncon == 0  # (not reset yet)
    setup.plant.reset(setup.q0)
    assert setup.plant.data.ncon > 0


def test_excluded_contacts_are_not_audited_and_an_unknown_body_is_an_error(tmp_path: Path) -> None:
    ball = {"name": "ball", "type": "sphere", "pos": [0.3, 0.3, 0.3], "radius": 0.02}
    config = _overlap(tmp_path, scene={"obstacles": [ball]}, plant={"exclude_contacts": [["ball", "link_b"]]})
    setup = build(config)
    assert setup.plant.audit is not None
    labels = {p.label for p in setup.plant.audit.pairs}
    assert labels == {"link_a/#0 – ball", "link_c/#0 – ball", "base_link/#0 – link_b/#0", "base_link/#0 – link_c/#0"}
    with pytest.raises(InputError, match=r"^plant\.exclude_contacts\[0\]: 'nowhere' is not a body"):
        build(_overlap(tmp_path, plant={"exclude_contacts": [["link_a", "nowhere"]]}))


def test_self_collision_pairs_are_audited_on_request(tmp_path: Path) -> None:
    ball = {"name": "ball", "type": "sphere", "pos": [0.3, 0.3, 0.3], "radius": 0.02}
    plain = build(_overlap(tmp_path, scene={"obstacles": [ball]}))
    own = build(_overlap(tmp_path, scene={"obstacles": [ball]}, metrics={"self_collision": True}))
    assert plain.plant.audit is not None
    assert own.plant.audit is not None
    # link_a–link_c is the arm's one non-adjacent pair
    added = set(own.plant.audit.pairs) - set(plain.plant.audit.pairs)
    assert {p.label for p in added} == {"link_a/#0 – link_c/#0"}


def test_a_scene_no_robot_geom_can_touch_is_a_warning(tmp_path: Path) -> None:
    ball = {"name": "ball", "type": "sphere", "pos": [0.3, 0.3, 0.3], "radius": 0.02}
    (tmp_path / "plain").mkdir()
    assert check_watched(build(_overlap(tmp_path / "plain", scene={"obstacles": [ball]}))) == []
    (tmp_path / "visual").mkdir()
    config = _overlap(tmp_path / "visual", scene={"obstacles": [ball]})
    # the arm's geoms made visual only: nothing of the robot can touch the ball
    visual = OVERLAP_XML.replace('mass="', 'contype="0" conaffinity="0" mass="')
    (tmp_path / "visual" / "overlap.xml").write_text(visual)
    setup = build(config)
    assert setup.plant.audit is not None
    assert setup.plant.audit.pairs == ()
    assert [f.key for f in check_watched(setup)] == ["scene.obstacles"]


def _inside(distance: np.ndarray, d_i: float) -> tuple[int, int]:
    """Control periods whose smallest distance is below ``d_i``, and how often the trace crosses it."""
    inside = distance < d_i
    return int(inside.sum()), int(np.count_nonzero(np.diff(inside.astype(int))))


@pytest.mark.parametrize("influence", [0.10, 0.05])
def test_influence_time_is_the_time_a_robot_obstacle_pair_spends_within_d_i(influence: float) -> None:
    """The audit's per-step count against the trace's per-period minima: within one period per crossing."""
    config = scene_run("qp", [{"type": "collision", "influence": influence}], duration=4.0)
    trace, metrics, _, _ = _judged(config)
    period = config.control_period
    periods, crossings = _inside(trace["min_distance"], influence)
    assert periods > 0  # the premise: link 3 comes within d_i of the post
    assert trace.meta["collision"]["influence"] == influence
    assert period * (periods - crossings) <= metrics.influence_time <= period * periods + 1e-12


def test_influence_time_counts_obstacles_only_and_is_nan_without_them(tmp_path: Path) -> None:
    """The zone's pairs are the robot–obstacle ones (the file's base box among the obstacles), not the arm's own."""
    ball = {"name": "ball", "type": "sphere", "pos": [2.0, 2.0, 2.0], "radius": 0.02}
    audit = build(_overlap(tmp_path, scene={"obstacles": [ball]}, metrics={"self_collision": True})).plant.audit
    assert audit is not None
    zone = {audit.pairs[k].label for k in audit.obstacle_pairs}
    assert zone == {
        "base_link/#0 – link_b/#0", "base_link/#0 – link_c/#0",  # the file's base is an obstacle to the links
        "link_a/#0 – ball", "link_b/#0 – ball", "link_c/#0 – ball",
    }  # fmt: skip
    assert "link_a/#0 – link_c/#0" in {p.label for p in audit.pairs}  # watched, outside the zone
    # the paper arm holds no geom off its chain: a self-collision limit alone watches no obstacle
    self_only = [{"type": "position"}, {"type": "collision", "pairs": [["robot", "robot"]]}]
    alone = build(_paper(duration=0.5, outer={"method": "qp", "limits": self_only}))
    assert alone.plant.audit is not None
    assert len(alone.plant.audit.obstacle_pairs) == 0
    assert math.isnan(alone.plant.audit.influence_time)


_SHAPES = """<mujoco><worldbody>
  <body><freejoint/><geom type="capsule" size="0.05 0.3"/></body>
  <body><freejoint/><geom type="cylinder" size="0.04 0.2"/></body>
  <body><freejoint/><geom type="box" size="0.1 0.05 0.2"/></body>
  <body><freejoint/><geom type="sphere" size="0.07"/></body>
  <body><freejoint/><geom type="ellipsoid" size="0.07 0.1 0.2"/></body>
  <geom type="plane" size="1 1 0.1" pos="0 0 -2"/>
</worldbody></mujoco>"""


def _shuffled(model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator, spread: float) -> None:
    """Place the free bodies at random within ``spread`` [m] of the origin, randomly turned."""
    for body in range(5):
        data.qpos[7 * body : 7 * body + 3] = rng.uniform(-spread, spread, 3)
        turn = rng.normal(size=4)
        data.qpos[7 * body + 3 : 7 * body + 7] = turn / np.linalg.norm(turn)
    mujoco.mj_kinematics(model, data)


def test_pair_bounds_are_below_every_distance_and_moves_bound_the_change() -> None:
    """Spheres ≤ mj_geomDistance (penetration too; none with a plane); no pair comes closer than its geoms moved."""
    from redqp.collision.distance import PairBounds, PairDistances
    from redqp.collision.pairs import GeomPair

    model = mujoco.MjModel.from_xml_string(_SHAPES)
    data = mujoco.MjData(model)
    ids = np.array([(i, j) for i in range(6) for j in range(i + 1, 6)])
    bounds = PairBounds(model, ids)
    plane = (model.geom_type[ids] == mujoco.mjtGeom.mjGEOM_PLANE).any(axis=1)
    assert plane.sum() == 5
    assert np.isinf(bounds.radius[plane]).all()
    assert np.isfinite(bounds.radius[~plane]).all()
    assert bounds.fits(model)
    wider = mujoco.MjModel.from_xml_string(_SHAPES.replace('size="0.07"', 'size="0.08"'))
    assert not bounds.fits(wider)  # (another sphere: the bounds are not its)
    pairs = [GeomPair(int(a), int(b), str(a), str(b)) for a, b in ids]
    distances = PairDistances(model, pairs, np.zeros(0, dtype=np.intp), 10.0)
    rng = np.random.default_rng(7)
    _shuffled(model, data, rng, 1.0)
    distances.distances(data)
    before, frames = distances.distance.copy(), (data.geom_xpos.copy(), data.geom_xmat.copy())
    assert (bounds.motion(data.geom_xpos, data.geom_xmat, *frames)[~plane] == 0.0).all()  # (not moved)
    spared = 0
    for spread in np.repeat([0.3, 1.0, 3.0], 100):
        _shuffled(model, data, rng, spread)
        smallest, closest = distances.distances(data)
        assert (smallest, closest) == (distances.distance.min(), distances.closest())
        assert (distances.distance >= bounds.lower(data.geom_xpos) - 1e-12).all()
        moved = bounds.motion(data.geom_xpos, data.geom_xmat, *frames)
        assert np.isinf(moved[plane]).all()
        assert (distances.distance >= before - moved - 1e-12).all()
        spared += int((bounds.lower(data.geom_xpos) > smallest + 1e-3).sum())
        before, frames = distances.distance.copy(), (data.geom_xpos.copy(), data.geom_xmat.copy())
    assert spared > 0  # (pairs a call was spared for)


def test_the_batch_audit_counts_as_each_run_alone(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The audits of a batch checked together (BatchAudit) count what each counts on its own, step for step.

    Random walks of the overlap arm beside a ball (moves of up to 0.02 rad, now and then a jump):
    the closest pair is sometimes the arm's own (outside the zone), and then the zone's pairs
    must still be evaluated; the bounds carried from step to step spare most calls.
    """
    ball = {"name": "ball", "type": "sphere", "pos": [0.25, 0.1, 0.35], "radius": 0.03}
    config = _overlap(tmp_path, scene={"obstacles": [ball]}, metrics={"self_collision": True})
    nsim, steps = 6, 300
    alone = [build(config).plant.audit for _ in range(nsim)]
    together = [build(config).plant.audit for _ in range(nsim)]
    model = build(config).plant.model
    batch = mujoco.batch.Batch(model, nsim, nthread=1, persistent=True)
    audit = BatchAudit.of(together, batch)
    assert audit is not None
    calls = 0
    distance = mujoco.mj_geomDistance

    def counted(*args: Any) -> float:
        nonlocal calls
        calls += 1
        return float(distance(*args))

    qpos = batch.bind("qpos")
    rng = np.random.default_rng(3)
    q = rng.uniform(-2.0, 2.0, (nsim, model.nq))
    data = mujoco.MjData(model)
    self_closest = checks = 0
    for step in range(steps):
        jump = rng.random(nsim) < 0.05
        q += np.where(jump[:, None], rng.uniform(-2.0, 2.0, q.shape), rng.uniform(-0.02, 0.02, q.shape))
        qpos[:] = q
        batch.forward()
        sims = list(range(nsim)) if step % 7 else [0, 2, 3]  # (now and then some simulations alone)
        with monkeypatch.context() as patch:
            patch.setattr(mujoco, "mj_geomDistance", counted)
            audit.check(sims)
        checks += len(sims)
        for i in sims:
            one = alone[i]
            assert one is not None
            one.check(batch.get_data(i, data))
            d = one._distances.distance
            k = int(np.argmin(d))
            self_closest += int(d[k] < one.influence and k not in one.obstacle_pairs)
        for one, many in zip(alone, together, strict=True):
            assert one is not None
            assert many is not None
            assert many.period_min == one.period_min
            assert many.influence_steps == one.influence_steps
            assert many.summary() == one.summary()
    assert self_closest > 0  # the branch where the zone's pairs must be evaluated
    first = together[0]
    assert first is not None
    assert 0 < first.influence_steps < steps
    assert any(a is not None and a.first_contact is not None for a in together)  # (contacts read too)
    assert calls < 0.5 * checks * len(first.pairs)  # (the bounds spared most calls)
