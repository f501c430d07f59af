r"""Obstacles of a run, compiled into the robot's model, and moved with time.

Each obstacle is a body of its own, a child of the world, carrying one geom; body and geom are
named after the obstacle. A fixed obstacle's body is welded to the world; a moving one is a
mocap body, placed kinematically at

.. math::
    p(t) = p_0 + v\,t \qquad [\mathrm{m}],

``v`` the obstacle's constant velocity [m/s], by :meth:`Scene.place` on any ``MjData`` of a model
compiled with it (the plant before each of its integration steps, a controller at its control
step). Obstacle geoms collide (``contype = conaffinity = 1``) and are massless (density 0), so
they change neither the robot's dynamics nor its potential energy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from redqp.errors import InputError
from redqp.robots.planar import DECORATION_GROUP

FloatArray = NDArray[np.float64]

_GEOM_TYPES = {
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
}
#: The obstacle shapes a scene accepts.
SHAPES = tuple(_GEOM_TYPES)
_RGBA = (0.85, 0.35, 0.25, 0.6)


@dataclass(frozen=True)
class Obstacle:
    """One obstacle: a shape at a place, fixed or moving at constant velocity.

    Attributes:
        name: Name of its body and geom (unique in the model).
        shape: ``sphere``, ``box``, ``capsule`` or ``cylinder``.
        centre: Centre at ``t = 0`` [m] (3,): a sphere's or box's ``pos``, a capsule's or
            cylinder's segment midpoint.
        size: MuJoCo's geom size [m]: ``(r,)`` sphere, ``(hx, hy, hz)`` box half-sizes,
            ``(r, h)`` capsule and cylinder (radius, half-length).
        quat: Orientation ``(w, x, y, z)``; a capsule's or cylinder's axis is its local z.
        velocity: Constant velocity [m/s] (3,); zero for a fixed obstacle.
    """

    name: str
    shape: str
    centre: tuple[float, float, float]
    size: tuple[float, ...]
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def moving(self) -> bool:
        return any(v != 0.0 for v in self.velocity)

    @classmethod
    def segment(
        cls,
        name: str,
        shape: str,
        fromto: Sequence[float],
        radius: float,
        velocity: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> Obstacle:
        """A capsule or cylinder between two points ``fromto = (x₁, y₁, z₁, x₂, y₂, z₂)`` [m]."""
        a, b = np.asarray(fromto[:3], dtype=float), np.asarray(fromto[3:], dtype=float)
        axis = b - a
        length = float(np.linalg.norm(axis))
        if length <= 0:
            raise InputError(f"obstacle {name!r}: fromto must name two distinct points, got {list(fromto)}")
        quat = np.zeros(4)
        mujoco.mju_quatZ2Vec(quat, axis / length)
        centre = 0.5 * (a + b)
        return cls(
            name,
            shape,
            (float(centre[0]), float(centre[1]), float(centre[2])),
            (float(radius), 0.5 * length),
            (float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3])),
            (float(velocity[0]), float(velocity[1]), float(velocity[2])),
        )

    def add_to(self, spec: mujoco.MjSpec) -> None:
        """Add this obstacle's body (mocap when moving) and geom to ``spec``'s world body."""
        body = spec.worldbody.add_body(name=self.name, pos=list(self.centre), quat=list(self.quat), mocap=self.moving)
        size = [*self.size, 0.0, 0.0][:3]
        body.add_geom(
            name=self.name,
            type=_GEOM_TYPES[self.shape],
            size=size,
            contype=1,
            conaffinity=1,
            density=0.0,
            rgba=list(_RGBA),
        )


def add_scene(
    spec: mujoco.MjSpec,
    obstacles: Sequence[Obstacle],
    exclude: Sequence[Sequence[str]] = (),
    links_collide: bool = False,
) -> None:
    """Edit ``spec``: add ``obstacles``, exclude the body pairs ``exclude``, make contacts physical.

    With obstacles, MuJoCo's contact flag is enabled (a file or built-in arm that disables
    contacts gets them back), and ``links_collide`` gives every geom below the world's direct
    geoms (the arm's links) but the decorations (geom group
    :data:`~redqp.robots.planar.DECORATION_GROUP`, the joint-axis marks) ``contype = conaffinity = 1``:
    the built-in arms carry visual-only geoms, which an obstacle could not touch otherwise.

    Raises:
        InputError: An obstacle's name is already a body or geom of the model
            (``scene.obstacles[i].name``), or an excluded body does not exist
            (``plant.exclude_contacts[k]``).
    """
    bodies = [b.name for b in spec.bodies]
    geoms = [g.name for g in spec.geoms]
    if links_collide and obstacles:
        for geom in spec.geoms:
            if geom.parent.name != "world" and geom.group != DECORATION_GROUP:
                geom.contype = 1
                geom.conaffinity = 1
    for i, obstacle in enumerate(obstacles):
        if obstacle.name in bodies or obstacle.name in geoms:
            raise InputError(
                f"scene.obstacles[{i}].name: {obstacle.name!r} is already a body or geom of the robot's model; "
                "allowed: a name the model does not use"
            )
        obstacle.add_to(spec)
    names = [b.name for b in spec.bodies]
    for k, pair in enumerate(exclude):
        for name in pair:
            if name not in names:
                allowed = [b for b in names if b]
                raise InputError(
                    f"plant.exclude_contacts[{k}]: {name!r} is not a body of the model; allowed: {allowed}"
                )
        spec.add_exclude(bodyname1=pair[0], bodyname2=pair[1])
    if obstacles:
        spec.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)


class Scene:
    """The obstacles of a compiled model, and where the moving ones are at time ``t``.

    Args:
        model: A model compiled with :func:`add_scene` (the plant's or a controller's: the ids
            are the same).
        obstacles: The obstacles added.
    """

    def __init__(self, model: mujoco.MjModel, obstacles: Sequence[Obstacle]) -> None:
        self.obstacles = tuple(obstacles)
        self.bodies = np.array([model.body(o.name).id for o in self.obstacles], dtype=np.intp)
        self.geoms = np.array([model.geom(o.name).id for o in self.obstacles], dtype=np.intp)
        moving = [o for o in self.obstacles if o.moving]
        self._mocap = np.array([model.body_mocapid[model.body(o.name).id] for o in moving], dtype=np.intp)
        self._start = np.array([o.centre for o in moving]).reshape(-1, 3)
        self._velocity = np.array([o.velocity for o in moving]).reshape(-1, 3)
        self.moving = bool(moving)
        self._body_velocity = np.zeros((model.nbody, 3))
        for o in moving:
            self._body_velocity[model.body(o.name).id] = o.velocity

    def place(self, data: mujoco.MjData, t: float) -> None:
        """Put the moving obstacles where they are at time ``t`` [s] (``mocap_pos``; kinematics not rerun)."""
        if self.moving:
            self.write(data.mocap_pos, t)

    def write(self, mocap_pos: FloatArray, t: float) -> None:
        """Write ``p₀ + v t`` [m] of the moving obstacles at time ``t`` [s] into ``mocap_pos`` (nmocap, 3).

        ``mocap_pos``: an ``MjData``'s, or one simulation's row of a :class:`mujoco.batch.Batch`'s.
        """
        mocap_pos[self._mocap] = self._start + t * self._velocity

    def body_velocity(self) -> FloatArray:
        """(nbody, 3) linear velocity [m/s] of every body's frame that the scene moves (zero elsewhere)."""
        return self._body_velocity.copy()
