"""Which geom pairs a run watches: groups of geoms resolved to filtered pairs of MuJoCo geom ids.

A pair specification is a list of ``[A, B]`` entries; ``A`` and ``B`` are each a *group*:

- ``robot``: the geoms of the controlled chain, i.e. of every body moved by one of the robot's
  joints (:func:`chain_bodies`);
- ``obstacles``: every other geom of the model: the scene's obstacles (static or moved
  kinematically) and the file's own geoms off the chain (a floor, a table, a base welded to the
  world);
- a body name (all of its geoms), a geom name, or a list of such names and groups.

Every combination of a geom of ``A`` with a geom of ``B`` is a candidate; a candidate is dropped,
as a user expects, when

- both geoms are on the same body, or on bodies welded together;
- the bodies are parent and child (adjacent links, whose geoms meet at the joint by design);
  bodies welded together count as one, and a first link is the child of the fixed base body it
  hangs from (MuJoCo's own contact filter keeps that pair, since the base is welded to the world:
  that is how a stock URDF's overlapping base and first link touch on the plant), and a link
  hanging from the world body the child of its geoms (a URDF's root link becomes the world
  body), except its planes and height fields (a floor is nobody's parent);
- neither geom is on the robot's chain (nothing the controller does changes their distance);
- their ``contype``/``conaffinity`` bits are incompatible (neither ``contype₁ & conaffinity₂`` nor
  ``contype₂ & conaffinity₁``: MuJoCo would never let them touch, as for visual-only meshes);
- the model's ``<exclude>`` elements or ``exclude`` (body-name pairs, ``plant.exclude_contacts``)
  name their two bodies.

Pairs are unordered: each appears once, with the lower geom id first.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from redqp.errors import InputError

#: The two named groups of a pair specification.
GROUPS = ("robot", "obstacles")


@dataclass(frozen=True)
class GeomPair:
    """Two geoms whose signed distance is watched.

    Attributes:
        geom1: MuJoCo geom id of the first geom (the lower id).
        geom2: Geom id of the second.
        label1: ``body/geom`` of the first (``body/#k`` for the body's k-th unnamed geom; the
            body's name alone when the geom has the body's name, as a scene obstacle does).
        label2: The same for the second.
    """

    geom1: int
    geom2: int
    label1: str
    label2: str

    @property
    def label(self) -> str:
        """``label1 – label2``, for messages and reports."""
        return f"{self.label1} – {self.label2}"


def chain_bodies(model: mujoco.MjModel, joint_ids: Iterable[int]) -> frozenset[int]:
    """Ids of the bodies moved by the joints ``joint_ids``: their bodies and every descendant."""
    moving = {int(model.jnt_bodyid[j]) for j in joint_ids}
    out = set()
    for body in range(1, model.nbody):
        b = body
        while b > 0:
            if b in moving:
                out.add(body)
                break
            b = int(model.body_parentid[b])
    return frozenset(out)


def geom_label(model: mujoco.MjModel, geom: int) -> str:
    """``body/geom`` naming geom ``geom`` (see :class:`GeomPair`)."""
    body = int(model.geom_bodyid[geom])
    body_name = model.body(body).name or f"body#{body}"
    name = model.geom(geom).name
    if name == body_name:
        return body_name
    if name:
        return f"{body_name}/{name}"
    first = int(model.body_geomadr[body])
    return f"{body_name}/#{geom - first}"


def _names(spec: Any, where: str) -> list[str]:
    """A group given as one name or a list of names, as a list of strings."""
    items = spec if isinstance(spec, list | tuple) else [spec]
    if not items or not all(isinstance(item, str) for item in items):
        raise InputError(
            f"{where}: a group must be a name or a non-empty list of names, got {spec!r}; allowed: "
            "'robot', 'obstacles', a body name, a geom name, or a list of them"
        )
    return list(items)


def _group(model: mujoco.MjModel, spec: Any, robot_bodies: frozenset[int], where: str) -> list[int]:
    """The geom ids of one group (in model order, without repeats)."""
    bodies = [model.body(b).name for b in range(model.nbody)]
    geoms = [model.geom(g).name for g in range(model.ngeom)]
    chosen: set[int] = set()
    on_chain = [int(model.geom_bodyid[g]) in robot_bodies for g in range(model.ngeom)]
    for name in _names(spec, where):
        if name == "robot":
            chosen.update(g for g in range(model.ngeom) if on_chain[g])
        elif name == "obstacles":
            chosen.update(g for g in range(model.ngeom) if not on_chain[g])
        elif name in bodies:
            body = bodies.index(name)
            chosen.update(g for g in range(model.ngeom) if model.geom_bodyid[g] == body)
        elif name and name in geoms:
            chosen.add(geoms.index(name))
        else:
            named_bodies = [b for b in bodies if b and b != "world"]
            named_geoms = [g for g in geoms if g]
            raise InputError(
                f"{where}: {name!r} is not a group, body or geom of the model; allowed: "
                f"{list(GROUPS)}, a body of {named_bodies} or a geom of {named_geoms}"
            )
    return sorted(chosen)


def _excluded_bodies(model: mujoco.MjModel, exclude: Sequence[Sequence[str]], where: str) -> set[frozenset[int]]:
    """Body-id pairs excluded by the model's ``<exclude>`` elements and by ``exclude`` (names)."""
    out = {
        frozenset((int(sig >> 16), int(sig & 0xFFFF))) for sig in np.asarray(model.exclude_signature, dtype=np.int64)
    }
    bodies = [model.body(b).name for b in range(model.nbody)]
    for k, pair in enumerate(exclude):
        if len(pair) != 2:
            raise InputError(f"{where}[{k}]: an excluded contact is a pair of body names [a, b], got {list(pair)}")
        for name in pair:
            if name not in bodies:
                named = [b for b in bodies if b]
                raise InputError(f"{where}[{k}]: {name!r} is not a body of the model; allowed: {named}")
        out.add(frozenset(bodies.index(name) for name in pair))
    return out


def _parent_links(model: mujoco.MjModel, body: int) -> set[int]:
    """The bodies a body's link hangs from: its weld group's parent group.

    For a link whose joint hangs from another moving link, every body welded to that link; for a
    link hanging from a body welded to the world (a fixed base), that body and its static
    ancestors short of the world body; for a link hanging from the world body itself, the world
    body (MuJoCo's URDF import turns a URDF's root link into the world body's geoms). The world
    body's planes and height fields are no parent link (see :func:`adjacent`).
    """
    root = int(model.body_weldid[body])
    if root == 0:
        return set()
    parent = int(model.body_parentid[root])
    weld = int(model.body_weldid[parent])
    if weld:
        return {b for b in range(model.nbody) if int(model.body_weldid[b]) == weld}
    out = set()
    if parent == 0:
        out.add(0)
    while parent > 0:
        out.add(parent)
        parent = int(model.body_parentid[parent])
    return out


def adjacent(model: mujoco.MjModel, body1: int, body2: int) -> bool:
    """Same rigid body (welded together), or parent and child links (see :func:`_parent_links`)."""
    if int(model.body_weldid[body1]) == int(model.body_weldid[body2]) != 0 or body1 == body2:
        return True
    return body1 in _parent_links(model, body2) or body2 in _parent_links(model, body1)


_GROUND = (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_HFIELD)


def adjacent_geoms(model: mujoco.MjModel, geom1: int, geom2: int) -> bool:
    """:func:`adjacent` for the geoms' bodies, but a ground (plane, height field) is nobody's parent link."""
    if int(model.geom_type[geom1]) in _GROUND or int(model.geom_type[geom2]) in _GROUND:
        b1, b2 = int(model.geom_bodyid[geom1]), int(model.geom_bodyid[geom2])
        return b1 == b2
    return adjacent(model, int(model.geom_bodyid[geom1]), int(model.geom_bodyid[geom2]))


def compatible(model: mujoco.MjModel, geom1: int, geom2: int) -> bool:
    """Whether MuJoCo's ``contype``/``conaffinity`` bits let the two geoms touch."""
    t1, a1 = int(model.geom_contype[geom1]), int(model.geom_conaffinity[geom1])
    t2, a2 = int(model.geom_contype[geom2]), int(model.geom_conaffinity[geom2])
    return bool((t1 & a2) or (t2 & a1))


def resolve_pairs(
    model: mujoco.MjModel,
    spec: Sequence[Sequence[Any]],
    robot_bodies: Iterable[int],
    where: str,
    exclude: Sequence[Sequence[str]] = (),
) -> tuple[GeomPair, ...]:
    """The filtered geom pairs of a pair specification (see the module docstring).

    Args:
        model: The compiled model (robot, scene obstacles and the file's other geoms).
        spec: A list of ``[A, B]`` groups.
        robot_bodies: Ids of the bodies of the controlled chain (:func:`chain_bodies`).
        where: The key path of ``spec`` for messages, e.g. ``outer.limits[1].pairs``.
        exclude: Body-name pairs whose contacts are excluded (``plant.exclude_contacts``).

    Returns:
        The pairs in order of (geom1, geom2), each once.

    Raises:
        InputError: A malformed entry, or a name that is no group, body or geom; the message
            names ``where``, the entry and what is allowed.
    """
    chain = frozenset(int(b) for b in robot_bodies)
    excluded = _excluded_bodies(model, exclude, "plant.exclude_contacts")
    found: set[tuple[int, int]] = set()
    for k, entry in enumerate(spec):
        if not isinstance(entry, list | tuple) or len(entry) != 2:
            raise InputError(
                f"{where}[{k}]: a pair is a list of two groups [A, B], got {entry!r}; allowed: groups 'robot', "
                "'obstacles', a body name, a geom name, or a list of them"
            )
        first = _group(model, entry[0], chain, f"{where}[{k}][0]")
        second = _group(model, entry[1], chain, f"{where}[{k}][1]")
        for g1 in first:
            for g2 in second:
                pair = (min(g1, g2), max(g1, g2))
                if pair[0] == pair[1] or pair in found:
                    continue
                b1, b2 = int(model.geom_bodyid[pair[0]]), int(model.geom_bodyid[pair[1]])
                if b1 not in chain and b2 not in chain:
                    continue
                if adjacent_geoms(model, *pair) or not compatible(model, *pair):
                    continue
                if frozenset((b1, b2)) in excluded:
                    continue
                found.add(pair)
    return tuple(GeomPair(g1, g2, geom_label(model, g1), geom_label(model, g2)) for g1, g2 in sorted(found))
