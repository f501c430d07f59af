"""What a frame shows besides the model's own geoms, and where the default camera looks from.

**The default camera** is a free camera (azimuth, elevation, distance, look-at point) framing
every point the video shows: the bodies of the arm at :data:`FIT_POSES` instants, the reference
path and the tool's path. Its direction: for a planar task, straight at the task plane (its first
axis to the right, its second up); otherwise from the side of the path away from the arm's base,
turned by :data:`SIDE_AZIMUTH_DEG` and looking down by :data:`DOWN_ELEVATION_DEG`. Its distance
is the smallest at which every point is inside the view with a margin of :data:`MARGIN`: with
``f``, ``u``, ``r`` the camera's forward, up and right axes, ``tan(fovy/2) = t`` and the aspect
ratio ``a``, a point at ``(X, Y, Z)`` from the look-at point along ``(r, u, f)`` is in view at
distance ``d`` when ``|Y| ≤ t (d + Z) / MARGIN`` and ``|X| ≤ a t (d + Z) / MARGIN``.

**Overlays** (geoms added to the ``MjvScene`` after the model's): a backdrop facing the camera
behind everything, the reference path (grey), the tool's path up to the frame's time (the
method's colour), a red sphere on each joint outside its range, the desired (thin, light) and
actual (solid) tool frames for pose tasks, and,
for a model with no visible geom on its arm (a mesh-stripped file without collision geoms), a
skeleton of capsules from body to body with the joint axes marked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from matplotlib.colors import to_rgba
from numpy.typing import NDArray

from redqp.render.palette import method_color
from redqp.render.replay import Replay

FloatArray = NDArray[np.float64]

#: Instants of the replayed interval at which the arm's bodies are placed to fit the default camera.
FIT_POSES = 24
#: The view's extent over the fitted points' extent (room around the arm and the paths).
MARGIN = 1.15
#: The default camera's turn from straight at the path (spatial arms) [deg], and its look down [deg].
SIDE_AZIMUTH_DEG = 50.0
DOWN_ELEVATION_DEG = -20.0
#: Geom groups of MuJoCo's convention: 0–2 visual, 3 the collision geoms of Menagerie's files.
VISUAL_GROUPS = (0, 1, 2)
COLLISION_GROUP = 3

BACKDROP_RGBA = (0.8, 0.82, 0.86, 1.0)
FLOOR_RGBA = (0.6, 0.62, 0.66, 1.0)
REFERENCE_RGBA = (0.45, 0.45, 0.48, 1.0)
SKELETON_RGBA = (0.55, 0.57, 0.62, 1.0)
JOINT_RGBA = (0.2, 0.2, 0.22, 1.0)
#: A joint outside its range is marked by a sphere of this colour on its axis.
VIOLATION_RGBA = (0.9, 0.1, 0.1, 1.0)
#: x, y, z axes of a drawn tool frame.
AXIS_RGBA = ((0.85, 0.1, 0.1, 1.0), (0.1, 0.65, 0.1, 1.0), (0.1, 0.25, 0.9, 1.0))
_EYE = np.eye(3).ravel()
Rgba = tuple[float, ...]
_ZERO = np.zeros(3)


@dataclass(frozen=True)
class View:
    """A free camera: look-at point [m], distance [m], azimuth and elevation [deg] (MuJoCo's ``mjvCamera``)."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float

    def camera(self) -> mujoco.MjvCamera:
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = self.lookat
        cam.distance = self.distance
        cam.azimuth = self.azimuth
        cam.elevation = self.elevation
        return cam


def camera_axes(azimuth: float, elevation: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Forward, up and right unit vectors of a free camera (MuJoCo's convention, z up)."""
    a, e = math.radians(azimuth), math.radians(elevation)
    forward = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    up = np.array([-math.sin(e) * math.cos(a), -math.sin(e) * math.sin(a), math.cos(e)])
    return forward, up, np.cross(forward, up)


def _angles(forward: FloatArray, up: FloatArray) -> tuple[float, float]:
    """Azimuth and elevation [deg] of a camera looking along ``forward`` with ``up`` as close to up as it can."""
    elevation = math.degrees(math.asin(float(np.clip(forward[2], -1.0, 1.0))))
    if abs(forward[2]) < 1.0 - 1e-9:
        return math.degrees(math.atan2(forward[1], forward[0])), elevation
    sign = -1.0 if forward[2] < 0 else 1.0  # straight down (up): up = ∓(cos a, sin a, 0)
    return math.degrees(math.atan2(-sign * up[1], -sign * up[0])), elevation


def view_angles(replay: Replay) -> tuple[float, float]:
    """The default camera's azimuth and elevation [deg] for a run (see the module docstring)."""
    plane = getattr(replay.robot.task, "plane", None)
    if isinstance(plane, str):
        right, up = (np.eye(3)["xyz".index(c)] for c in plane)
        return _angles(-np.cross(right, up), up)
    base = replay.robot.mj_model.body_pos[1] if replay.robot.mj_model.nbody > 1 else np.zeros(3)
    towards = base - replay.reference.mean(axis=0)
    towards[2] = 0.0
    azimuth = math.degrees(math.atan2(towards[1], towards[0])) if np.linalg.norm(towards) > 1e-6 else 180.0
    return azimuth + SIDE_AZIMUTH_DEG, DOWN_ELEVATION_DEG


def fit_view(
    points: FloatArray, azimuth: float, elevation: float, fovy_deg: float, aspect: float, pad: float = 0.0
) -> View:
    """The free camera along (azimuth, elevation) nearest to ``points`` (k, 3) [m] that shows them all.

    ``pad`` [m] widens every point sideways (the radius of the geoms around the body origins).
    """
    forward, up, right = camera_axes(azimuth, elevation)
    x, y = points @ right, points @ up
    centre = right * (x.max() + x.min()) / 2 + up * (y.max() + y.min()) / 2 + forward * float(np.mean(points @ forward))
    rel = points - centre
    x, y, z = np.abs(rel @ right) + pad, np.abs(rel @ up) + pad, rel @ forward
    tan_y = math.tan(math.radians(fovy_deg) / 2)
    needed = np.maximum(MARGIN * y / tan_y, MARGIN * x / (tan_y * aspect)) - z
    size = float(np.max(np.ptp(points, axis=0))) or 1.0
    distance = max(float(needed.max()), float(np.max(-z)) + 0.05 * size, 0.05 * size)
    return View((float(centre[0]), float(centre[1]), float(centre[2])), distance, azimuth, elevation)


def body_points(replay: Replay, data: mujoco.MjData, times: FloatArray) -> FloatArray:
    """The arm's body origins and geom centres at ``times`` [s], stacked (k, 3) [m].

    The world's own geoms count too (obstacles of the scene), except planes and any larger than
    half the model's extent (a floor).
    """
    model = replay.robot.mj_model
    world = (model.geom_bodyid == 0) & (model.geom_rbound > 0) & (model.geom_rbound < 0.5 * model.stat.extent)
    keep = (model.geom_bodyid > 0) | world
    out = []
    for t in times:
        replay.pose(data, float(t))
        out.append(data.xpos[1:])
        out.append(data.geom_xpos[keep])
    return np.vstack(out)


def default_view(replays: list[Replay], start: float, end: float, aspect: float) -> View:
    """The default camera framing every run of ``replays`` over [start, end] [s] (the first run's direction)."""
    first = replays[0]
    times = np.linspace(start, end, FIT_POSES)
    points = [body_points(r, mujoco.MjData(r.robot.mj_model), times) for r in replays]
    points += [p for r in replays for p in (r.reference, r.tool)]
    azimuth, elevation = view_angles(first)
    model = first.robot.mj_model
    arm = (model.geom_bodyid > 0) | (model.geom_rbound < 0.1 * model.stat.extent)  # the arm and small base geoms
    pad = float(model.geom_rbound[arm].max()) if np.any(arm) else 0.0
    return fit_view(np.vstack(points), azimuth, elevation, float(model.vis.global_.fovy), aspect, min(pad, 0.1))


def geom_groups(model: mujoco.MjModel) -> tuple[int, ...]:
    """The geom groups to show: the visual ones, and the collision group where the arm has no visual geom."""
    arm = model.geom_bodyid > 0
    visible = arm & (model.geom_rgba[:, 3] > 0)
    if np.any(visible & np.isin(model.geom_group, VISUAL_GROUPS)):
        return VISUAL_GROUPS
    return (*VISUAL_GROUPS, COLLISION_GROUP)


def scene_option(model: mujoco.MjModel) -> mujoco.MjvOption:
    """What to draw of the model: :func:`geom_groups`, no site other than group 0's."""
    option = mujoco.MjvOption()
    groups = geom_groups(model)
    for g in range(len(option.geomgroup)):
        option.geomgroup[g] = 1 if g in groups else 0
    return option


def bare_bodies(model: mujoco.MjModel) -> NDArray[np.bool_]:
    """Per body, whether it has no geom to show in :func:`geom_groups` (the world body never counts as bare)."""
    shown = (model.geom_rgba[:, 3] > 0) & np.isin(model.geom_group, geom_groups(model))
    bare = np.ones(model.nbody, dtype=bool)
    bare[model.geom_bodyid[shown]] = False
    bare[0] = False
    return bare


def _add(
    scene: mujoco.MjvScene, kind: int, width: float, a: FloatArray, b: FloatArray, rgba: tuple[float, ...]
) -> None:
    """One connector geom (capsule, cylinder, line, arrow) from ``a`` to ``b`` [m], ``width`` its radius [m]."""
    if scene.ngeom >= scene.maxgeom:
        return
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, kind, np.zeros(3), np.zeros(3), _EYE, np.asarray(rgba, dtype=np.float32))
    mujoco.mjv_connector(geom, kind, width, np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    scene.ngeom += 1


def _polyline(scene: mujoco.MjvScene, points: FloatArray, width: float, rgba: Rgba) -> None:
    """Lines ``width`` pixels wide through ``points`` (k, 3) [m] (lines: capsules cost 5× the frame)."""
    line = mujoco.mjtGeom.mjGEOM_LINE
    colour = np.asarray(rgba, dtype=np.float32)
    keep = np.any(points[1:] != points[:-1], axis=1)
    for a, b in zip(points[:-1][keep], points[1:][keep], strict=True):
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, line, _ZERO, _ZERO, _EYE, colour)
        mujoco.mjv_connector(geom, line, width, a, b)
        scene.ngeom += 1


def _frame(scene: mujoco.MjvScene, pos: FloatArray, rot: FloatArray, length: float, width: float, alpha: float) -> None:
    """A tool frame: its x, y, z axes (red, green, blue) ``length`` [m] long, lines ``width`` pixels wide."""
    for k in range(3):
        rgba = (*AXIS_RGBA[k][:3], alpha)
        _add(scene, mujoco.mjtGeom.mjGEOM_LINE, width, pos, pos + length * rot[:, k], rgba)


def add_backdrop(scene: mujoco.MjvScene, distance: float) -> None:
    """A light panel facing the first GL camera of ``scene``, ``distance`` [m] in front of it, filling the view."""
    cam = scene.camera[0]
    forward, up = np.asarray(cam.forward, dtype=float), np.asarray(cam.up, dtype=float)
    right = np.cross(forward, up)
    half = 4.0 * distance * max(cam.frustum_top, cam.frustum_width) / max(cam.frustum_near, 1e-9)
    if scene.ngeom >= scene.maxgeom:
        return
    mat = np.column_stack([right, up, -forward]).ravel()
    pos = np.asarray(cam.pos, dtype=float) + distance * forward
    geom = scene.geoms[scene.ngeom]
    size = np.array([half, half, 1e-3 * distance])
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_BOX, size, pos, mat, np.asarray(BACKDROP_RGBA, dtype=np.float32))
    scene.ngeom += 1


def add_floor(scene: mujoco.MjvScene, replay: Replay, data: mujoco.MjData, extent: float) -> None:
    """A floor under a spatial arm (gravity along −z): a square 3 extents wide under its base and its paths."""
    model = replay.robot.mj_model
    gravity = np.asarray(model.opt.gravity, dtype=float)
    if scene.ngeom >= scene.maxgeom or not (gravity[2] < 0 and np.allclose(gravity[:2], 0.0)):
        return
    base = model.geom_bodyid == 0
    bottoms = [
        data.geom_xpos[base, 2] - model.geom_rbound[base],
        data.xpos[1:2, 2],
        replay.tool[:, 2],
        replay.reference[:, 2],
    ]
    low = float(np.min(np.concatenate(bottoms))) - 0.01 * extent
    size = np.array([1.5 * extent, 1.5 * extent, 0.005 * extent])
    centre = np.array([data.xpos[1, 0], data.xpos[1, 1], low - size[2]])
    mujoco.mjv_initGeom(
        scene.geoms[scene.ngeom],
        mujoco.mjtGeom.mjGEOM_BOX,
        size,
        centre,
        np.eye(3).ravel(),
        np.asarray(FLOOR_RGBA, dtype=np.float32),
    )
    scene.ngeom += 1


def add_key_light(scene: mujoco.MjvScene) -> None:
    """A directional light from above and behind the first GL camera (the headlight alone shades flat)."""
    if scene.nlight >= len(scene.lights):
        return
    cam = scene.camera[0]
    forward, up = np.asarray(cam.forward, dtype=float), np.asarray(cam.up, dtype=float)
    direction = 0.6 * forward - up + 0.3 * np.cross(forward, up)
    light = scene.lights[scene.nlight]
    light.dir[:] = direction / np.linalg.norm(direction)
    light.pos[:] = np.asarray(cam.pos, dtype=float)
    light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    light.castshadow = False
    light.headlight = False
    light.ambient[:] = 0.0
    light.diffuse[:] = 0.45
    light.specular[:] = 0.2
    light.attenuation[:] = (1.0, 0.0, 0.0)
    light.cutoff = 180.0
    scene.nlight += 1


def add_skeleton(scene: mujoco.MjvScene, replay: Replay, data: mujoco.MjData, width: float) -> None:
    """For each body without a geom to show: a capsule from its parent to it, a dark mark on its joint axes.

    A file stripped of its meshes (and without collision primitives) has nothing else to draw; the
    tool gets a capsule from its body when that body is bare.
    """
    model = replay.robot.mj_model
    bare = bare_bodies(model)
    capsule, cylinder = mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER
    for b in np.flatnonzero(bare):
        parent = model.body_parentid[b]
        if np.any(data.xpos[parent] != data.xpos[b]):
            _add(scene, capsule, width, data.xpos[parent], data.xpos[b], SKELETON_RGBA)
    site = replay.robot.site_id
    if bare[model.site_bodyid[site]]:
        _add(scene, capsule, width, data.xpos[model.site_bodyid[site]], data.site_xpos[site], SKELETON_RGBA)
    for j in replay.robot.joint_ids:
        if bare[model.jnt_bodyid[j]]:
            centre, axis = data.xanchor[j], data.xaxis[j]
            _add(scene, cylinder, 1.6 * width, centre - 1.5 * width * axis, centre + 1.5 * width * axis, JOINT_RGBA)


@dataclass(frozen=True)
class Overlay:
    """Sizes of the overlays: line width [px] from the tile's height, solids [m] from the framed extent."""

    line_px: float
    solid_radius: float
    frame_length: float

    @classmethod
    def of(cls, extent: float, height: int) -> Overlay:
        """Sizes for a tile ``height`` pixels high framing ``extent`` metres."""
        return cls(line_px=max(1.5, height / 160), solid_radius=0.016 * extent, frame_length=0.15 * extent)


def add_violations(scene: mujoco.MjvScene, replay: Replay, data: mujoco.MjData, radius: float) -> None:
    """A red sphere of ``radius`` [m] on the axis of every joint outside its range at the pose of ``data``."""
    robot = replay.robot
    q = data.qpos[robot.qpos_adr]
    for j, outside in zip(robot.joint_ids, (q < robot.lower) | (q > robot.upper), strict=True):
        if outside and scene.ngeom < scene.maxgeom:
            rgba = np.asarray(VIOLATION_RGBA, dtype=np.float32)
            mujoco.mjv_initGeom(
                scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, radius), data.xanchor[j], _EYE, rgba
            )
            scene.ngeom += 1


def add_overlays(
    scene: mujoco.MjvScene,
    replay: Replay,
    data: mujoco.MjData,
    time: float,
    sizes: Overlay,
    lift: FloatArray | None = None,
) -> None:
    """The paths (the tool's up to ``time`` [s]), joints out of range, and for pose tasks both tool frames.

    ``data`` must hold the arm at ``time`` (:meth:`Replay.pose`). ``lift`` [m] moves the tool's
    path towards the camera, so that where it lies on the reference (tracking) it is drawn in front
    of it rather than fighting it in the depth buffer.
    """
    add_skeleton(scene, replay, data, sizes.solid_radius)
    add_violations(scene, replay, data, 3.5 * sizes.solid_radius)
    colour = to_rgba(method_color(replay.method))
    site = replay.robot.site_id
    done = int(np.searchsorted(replay.path_t, time, side="right"))
    trail = np.vstack([replay.tool[:done], data.site_xpos[site][None, :]])
    _polyline(scene, replay.reference, 2.0 * sizes.line_px, REFERENCE_RGBA)
    _polyline(scene, trail if lift is None else trail + lift, sizes.line_px, colour)
    if scene.ngeom < scene.maxgeom:
        geom = scene.geoms[scene.ngeom]
        size = np.full(3, sizes.solid_radius)
        mujoco.mjv_initGeom(
            geom,
            mujoco.mjtGeom.mjGEOM_SPHERE,
            size,
            data.site_xpos[site],
            np.eye(3).ravel(),
            np.asarray(colour, dtype=np.float32),
        )
        scene.ngeom += 1
    if replay.reference_quat is not None:
        pos, quat = replay.reference_at(time)
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, quat)
        _frame(scene, pos, rot.reshape(3, 3), 1.25 * sizes.frame_length, sizes.line_px, 0.5)
        _frame(
            scene, data.site_xpos[site], data.site_xmat[site].reshape(3, 3), sizes.frame_length, 2 * sizes.line_px, 1.0
        )


__all__ = [
    "FIT_POSES",
    "MARGIN",
    "Overlay",
    "View",
    "add_backdrop",
    "add_floor",
    "add_key_light",
    "add_overlays",
    "add_violations",
    "bare_bodies",
    "camera_axes",
    "default_view",
    "fit_view",
    "geom_groups",
    "scene_option",
    "view_angles",
]
