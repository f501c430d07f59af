"""Pair resolution and signed distances against closed forms and finite differences."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from redqp.collision import PairDistances, chain_bodies, resolve_pairs
from redqp.errors import InputError

#: A fixed base and three links (hinges about y, z, y) carrying capsules and a sphere, with static
#: obstacles in the world (a floor, a sphere, a capsule, a box) and a visual-only geom.
ARM_XML = """
<mujoco>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1" pos="0 0 -0.05"/>
    <body name="post">
      <geom name="ball" type="sphere" size="0.05" pos="0.3 0.25 0.35"/>
      <geom name="pole" type="capsule" size="0.03" fromto="-0.3 0.2 0 -0.3 0.2 0.6"/>
      <geom name="crate" type="box" size="0.1 0.05 0.08" pos="0.1 -0.35 0.3" euler="0 0 30"/>
    </body>
    <body name="base">
      <geom name="base_geom" type="cylinder" size="0.06 0.05" pos="0 0 0"/>
      <body name="link1" pos="0 0 0.05">
        <joint name="j1" type="hinge" axis="0 0 1"/>
        <geom name="link1_geom" type="capsule" size="0.03" fromto="0 0 0 0 0 0.3"/>
        <geom name="link1_shell" type="sphere" size="0.04" pos="0 0 0.15" contype="0" conaffinity="0"/>
        <body name="link2" pos="0 0 0.3">
          <joint name="j2" type="hinge" axis="0 1 0"/>
          <geom name="link2_geom" type="capsule" size="0.025" fromto="0 0 0 0.3 0 0"/>
          <body name="link3" pos="0.3 0 0">
            <joint name="j3" type="hinge" axis="0 1 0"/>
            <geom name="link3_geom" type="capsule" size="0.02" fromto="0 0 0 0.2 0 0"/>
            <geom name="tip" type="sphere" size="0.04" pos="0.2 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def arm() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(ARM_XML)


def _geom(model: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)


def _chain(model: mujoco.MjModel) -> frozenset[int]:
    return chain_bodies(model, range(model.njnt))


def _names(model: mujoco.MjModel, pairs) -> set[tuple[str, str]]:
    return {(model.geom(p.geom1).name, model.geom(p.geom2).name) for p in pairs}


def _at(model: mujoco.MjModel, q) -> mujoco.MjData:
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    return data


def _segment_distance(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    s = np.clip(np.dot(point - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(point - (a + s * (b - a))))


def _box_distance(point: np.ndarray, centre: np.ndarray, rot: np.ndarray, half: np.ndarray) -> float:
    local = rot.T @ (point - centre)
    return float(np.linalg.norm(local - np.clip(local, -half, half)))


def _closed_form(model: mujoco.MjModel, data: mujoco.MjData, obstacle: str) -> float:
    """The tip sphere's signed distance to an obstacle, from geometry alone."""
    tip = data.geom_xpos[_geom(model, "tip")]
    r = model.geom_size[_geom(model, "tip")][0]
    g = _geom(model, obstacle)
    centre, rot, size = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3), model.geom_size[g]
    if obstacle == "ball":
        return float(np.linalg.norm(tip - centre)) - size[0] - r
    if obstacle == "pole":
        axis = rot[:, 2] * size[1]
        return _segment_distance(tip, centre - axis, centre + axis) - size[0] - r
    return _box_distance(tip, centre, rot, size[:3]) - r


def _place_tip(model: mujoco.MjModel, target: np.ndarray, seed) -> np.ndarray:
    """Joint angles putting the tip sphere's centre at ``target`` (Gauss-Newton on the position)."""
    data = mujoco.MjData(model)
    q = np.array(seed, dtype=float)
    jac = np.zeros((3, model.nv))
    tip = _geom(model, "tip")
    for _ in range(100):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        error = target - data.geom_xpos[tip]
        if np.linalg.norm(error) < 1e-12:
            break
        mujoco.mj_jac(model, data, jac, None, data.geom_xpos[tip], model.geom_bodyid[tip])
        q += np.linalg.lstsq(jac, error, rcond=None)[0]
    assert np.linalg.norm(target - data.geom_xpos[tip]) < 1e-10
    return q


# -- distances against closed forms ----------------------------------------------------------------


@pytest.mark.parametrize("obstacle", ["ball", "pole", "crate"])
@pytest.mark.parametrize("gap", [0.05, 0.004, -0.01])
def test_tip_distance_matches_the_closed_form(arm: mujoco.MjModel, obstacle: str, gap: float) -> None:
    """Sphere–sphere, sphere–capsule and sphere–box, apart, near and penetrating (negative distance)."""
    g_obs, g_tip = _geom(arm, obstacle), _geom(arm, "tip")
    seed = np.array([0.0, 0.3, -0.6])
    data0 = _at(arm, seed)
    # a point at the wanted gap from the obstacle, towards the arm: the obstacle's surface point
    # nearest the tip at q = 0, pushed out along the normal
    fromto = np.zeros(6)
    mujoco.mj_geomDistance(arm, data0, g_obs, g_tip, 10.0, fromto)
    surface = fromto[:3]
    outward = fromto[3:] - fromto[:3]
    outward /= np.linalg.norm(outward)
    q = _place_tip(arm, surface + (gap + arm.geom_size[g_tip][0]) * outward, seed)
    data = _at(arm, q)
    pairs = resolve_pairs(arm, [[obstacle, "tip"]], _chain(arm), "pairs")
    dist = PairDistances(arm, pairs, np.arange(3), cutoff=1.0)
    dist.evaluate(data)
    expected = _closed_form(arm, data, obstacle)
    assert expected == pytest.approx(gap, abs=1e-9)
    assert dist.distance[0] == pytest.approx(expected, abs=1e-9)
    assert dist.distances(data) == (dist.distance[0], 0)  # the audit's lean call: the same number
    # witness points: p₂ − p₁ = d n̂, p₂ on the tip sphere's surface
    p1, p2 = dist.points[0]
    assert np.allclose(p2 - p1, dist.distance[0] * dist.normal[0], atol=1e-9)
    assert np.linalg.norm(p2 - data.geom_xpos[g_tip]) == pytest.approx(arm.geom_size[g_tip][0], abs=1e-9)
    assert np.linalg.norm(dist.normal[0]) == pytest.approx(1.0)


def test_sphere_pair_normal_points_from_geom1_to_geom2(arm: mujoco.MjModel) -> None:
    data = _at(arm, [0.4, -0.6, 0.8])
    pairs = resolve_pairs(arm, [["ball", "tip"]], _chain(arm), "pairs")
    assert pairs[0].geom1 == _geom(arm, "ball")  # the lower id first
    dist = PairDistances(arm, pairs, np.arange(3), cutoff=5.0)
    dist.evaluate(data)
    centres = data.geom_xpos[_geom(arm, "tip")] - data.geom_xpos[_geom(arm, "ball")]
    assert np.allclose(dist.normal[0], centres / np.linalg.norm(centres), atol=1e-12)


def test_pairs_beyond_the_cutoff_report_the_cutoff_and_a_zero_row(arm: mujoco.MjModel) -> None:
    data = _at(arm, np.zeros(3))
    pairs = resolve_pairs(arm, [["ball", "tip"]], _chain(arm), "pairs")
    dist = PairDistances(arm, pairs, np.arange(3), cutoff=0.01)
    dist.evaluate(data)
    assert _closed_form(arm, data, "ball") > 0.01
    assert dist.distance[0] == 0.01
    assert not dist.jacobian.any()
    with pytest.raises(InputError, match="cutoff"):
        PairDistances(arm, pairs, np.arange(3), cutoff=0.0)


# -- Jacobians against finite differences ----------------------------------------------------------


def _distances(arm: mujoco.MjModel, dist: PairDistances, q: np.ndarray) -> np.ndarray:
    dist.evaluate(_at(arm, q), jacobian=False)
    return dist.distance.copy()


def test_jacobian_rows_match_central_differences(arm: mujoco.MjModel) -> None:
    """∂d/∂q = n̂ᵀ(J₂ − J₁) at the witness points, against (d(q + h eᵢ) − d(q − h eᵢ)) / 2h."""
    pairs = resolve_pairs(arm, [["robot", "obstacles"], ["robot", "robot"]], _chain(arm), "pairs")
    dist = PairDistances(arm, pairs, np.arange(3), cutoff=10.0)
    rng = np.random.default_rng(3)
    h = 1e-6
    worst = 0.0
    checked = penetrating = 0
    cylinder = np.array(
        [mujoco.mjtGeom.mjGEOM_CYLINDER in (arm.geom_type[p.geom1], arm.geom_type[p.geom2]) for p in pairs]
    )
    for _ in range(20):
        q = rng.uniform(-2.5, 2.5, 3)
        dist.evaluate(_at(arm, q))
        jac, d0 = dist.jacobian.copy(), dist.distance.copy()
        numeric = np.empty_like(jac)
        for i in range(3):
            step = np.zeros(3)
            step[i] = h
            numeric[:, i] = (_distances(arm, dist, q + step) - _distances(arm, dist, q - step)) / (2 * h)
        # compared away from contact (|d| > 0.1 mm); penetrating pairs only for the primitives
        # whose depth MuJoCo computes in closed form (a cylinder's comes from its general convex
        # solver, whose witness points are not a smooth function of q)
        smooth = (d0 > 1e-4) | ((d0 < -1e-4) & ~cylinder)
        worst = max(worst, float(np.max(np.abs(jac[smooth] - numeric[smooth]))))
        checked += int(smooth.sum())
        penetrating += int((smooth & (d0 < 0)).sum())
    assert checked > 300
    assert penetrating > 5
    assert worst < 1e-6


def test_penetrating_pair_gradient_points_out(arm: mujoco.MjModel) -> None:
    """Inside the ball, moving along +∂d/∂q increases the distance (towards separation)."""
    g_ball = _geom(arm, "ball")
    data0 = _at(arm, np.zeros(3))
    q = _place_tip(arm, data0.geom_xpos[g_ball] + np.array([0.0, 0.0, 0.05]), [0.5, -0.5, 0.5])
    pairs = resolve_pairs(arm, [["ball", "tip"]], _chain(arm), "pairs")
    dist = PairDistances(arm, pairs, np.arange(3), cutoff=1.0)
    dist.evaluate(_at(arm, q))
    d0, grad = dist.distance[0], dist.jacobian[0].copy()
    assert d0 == pytest.approx(0.05 - 0.05 - 0.04, abs=1e-9)
    assert _distances(arm, dist, q + 1e-3 * grad / np.linalg.norm(grad))[0] > d0


# -- the pair filters ------------------------------------------------------------------------------


def test_self_pairs_drop_same_body_adjacent_links_and_visual_geoms(arm: mujoco.MjModel) -> None:
    pairs = resolve_pairs(arm, [["robot", "robot"]], _chain(arm), "pairs")
    # link1–link2 and link2–link3 are parent–child, link3/link3_geom–tip one body, link1_shell
    # visual only: only link1 against link3's two geoms remain
    assert _names(arm, pairs) == {("link1_geom", "link3_geom"), ("link1_geom", "tip")}


def test_robot_obstacle_pairs_keep_the_floor_drop_the_base_it_hangs_from(arm: mujoco.MjModel) -> None:
    pairs = resolve_pairs(arm, [["robot", "obstacles"]], _chain(arm), "pairs")
    names = _names(arm, pairs)
    assert ("floor", "link1_geom") in names  # the world body's own geom is no parent link
    assert ("base_geom", "link1_geom") not in names  # the fixed base link1 hangs from
    assert ("base_geom", "link2_geom") in names
    assert not any("link1_shell" in pair for pair in names)
    assert not any(a in {"ball", "pole", "crate", "floor"} and b == "base_geom" for a, b in names)  # both static
    assert all(p.geom1 < p.geom2 for p in pairs)


def test_pairs_are_unique_and_excludes_apply(arm: mujoco.MjModel) -> None:
    spec = [["robot", "obstacles"], ["tip", ["ball", "post"]], ["link3", "floor"]]
    pairs = resolve_pairs(arm, spec, _chain(arm), "pairs")
    assert len({(p.geom1, p.geom2) for p in pairs}) == len(pairs)
    assert len(pairs) == len(resolve_pairs(arm, [["robot", "obstacles"]], _chain(arm), "pairs"))
    kept = resolve_pairs(arm, [["robot", "obstacles"]], _chain(arm), "pairs", exclude=[["post", "link3"]])
    assert not any(
        arm.geom_bodyid[p.geom2] == arm.body("link3").id and arm.geom_bodyid[p.geom1] == arm.body("post").id
        for p in kept
    )
    assert len(kept) == len(pairs) - 2 * 3  # link3's two geoms against the post's three
    spec_xml = mujoco.MjSpec.from_string(ARM_XML)
    spec_xml.add_exclude(bodyname1="post", bodyname2="link3")
    excluded = spec_xml.compile()
    assert len(resolve_pairs(excluded, [["robot", "obstacles"]], _chain(excluded), "pairs")) == len(kept)


def test_labels_name_body_and_geom(arm: mujoco.MjModel) -> None:
    pair = resolve_pairs(arm, [["ball", "tip"]], _chain(arm), "pairs")[0]
    assert (pair.label1, pair.label2) == ("post/ball", "link3/tip")
    assert pair.label == "post/ball – link3/tip"


@pytest.mark.parametrize(
    ("spec", "exclude", "match"),
    [
        ([["robot", "shelf"]], (), r"^outer\.limits\[1\]\.pairs\[0\]\[1\]: 'shelf' is not a group, body or geom"),
        ([["robot"]], (), r"^outer\.limits\[1\]\.pairs\[0\]: a pair is a list of two groups"),
        ([["robot", []]], (), r"^outer\.limits\[1\]\.pairs\[0\]\[1\]: a group must be a name"),
        ([["robot", "obstacles"]], [["link1", "nowhere"]], r"^plant\.exclude_contacts\[0\]: 'nowhere' is not a body"),
    ],
)
def test_bad_pair_specifications_name_the_key_path(arm: mujoco.MjModel, spec, exclude, match: str) -> None:
    with pytest.raises(InputError, match=match) as info:
        resolve_pairs(arm, spec, _chain(arm), "outer.limits[1].pairs", exclude=exclude)
    assert "allowed" in str(info.value)
    assert "\n" not in str(info.value)


def test_a_link_hanging_from_the_world_body_is_the_child_of_its_geoms_but_not_of_the_floor() -> None:
    """MuJoCo's URDF import makes a URDF's root link the world body: its geoms are the first link's parent."""
    model = mujoco.MjModel.from_xml_string(
        """
        <mujoco><worldbody>
          <geom name="floor" type="plane" size="1 1 0.1"/>
          <geom name="root_mesh" type="box" size="0.05 0.05 0.05"/>
          <body name="link1"><joint type="hinge" axis="0 0 1"/>
            <geom name="l1" type="capsule" fromto="0 0 0 0 0 0.3" size="0.03"/>
            <body name="link2" pos="0 0 0.3"><joint type="hinge" axis="0 1 0"/>
              <geom name="l2" type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
            </body>
          </body>
        </worldbody></mujoco>
        """
    )
    pairs = resolve_pairs(model, [["robot", "obstacles"]], _chain(model), "pairs")
    assert _names(model, pairs) == {("floor", "l1"), ("floor", "l2"), ("root_mesh", "l2")}
