"""Planar serial chains of hinge joints moving in the xy plane, generated as MJCF.

Conventions shared with the paper's arm (:mod:`redqp.robots.paper_arm`): joint ``i`` is named
``qi`` and turns about +z, angles are measured from +x counter-clockwise, link ``i`` points along
its body's +x axis, link ``i + 1`` is attached at ``(lᵢ, 0, 0)``, and the end-effector site ``ee``
sits at the tip of the last link. Joint ranges are written to the MJCF (they become
``jnt_range``) but with ``limited="false"``: the plant never enforces them, redqp measures the
violations; a link without one (``lower = upper = None``) gets a joint with no range at all.
Each joint is driven by a torque motor of gear 1 whose ``ctrlrange`` is the torque
limit. Contacts are disabled and the geoms are purely visual; every body's inertia is explicit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from redqp.errors import InputError
from redqp.robots.model import RobotModel
from redqp.robots.taskspace import PlanarPosition, TaskSpace

#: Gravity of the vertical xy plane, y up [m/s²].
VERTICAL_PLANE_GRAVITY = (0.0, -9.81, 0.0)

# Defaults of generated chains: total length [m], linear density at the base [kg/m] tapering
# to half of it at the tip, joint range half-width [rad], and the factor by which torque limits
# exceed the worst static gravity torque (the remainder is left for acceleration).
_DEFAULT_TOTAL_LENGTH = 1.0
_DEFAULT_BASE_DENSITY = 4.0
_DEFAULT_RANGE = math.radians(150.0)
_DEFAULT_TORQUE_MARGIN = 3.0
_STANDARD_GRAVITY = 9.81
# Principal inertia about the link's own axis relative to the planar one: a slender link.
_AXIAL_INERTIA_RATIO = 0.1
_GEOM_RADIUS = 0.02
#: Joint-axis marks: a dark disc on the joint axis, this many link radii wide and thick [-].
_JOINT_MARK_RADIUS = 1.75
_JOINT_MARK_HALF_LENGTH = 1.25
_JOINT_MARK_RGBA = "0.2 0.2 0.22 1"
#: The geom group of the built-in arms' decorations (the joint-axis marks; ``arm7.xml`` uses it too):
#: drawn, never given contacts when a scene makes the links collide (see
#: :func:`redqp.robots.scene.add_scene`).
DECORATION_GROUP = 2
#: Link colours, cycled from the base (a colour-blind-safe set: blue, orange, green, vermilion,
#: purple, sky blue, yellow), so that neighbouring links are told apart in a rendered video.
LINK_RGBA = (
    "0.0 0.45 0.7 1",
    "0.9 0.6 0.0 1",
    "0.0 0.62 0.45 1",
    "0.84 0.37 0.0 1",
    "0.8 0.47 0.65 1",
    "0.34 0.71 0.91 1",
    "0.94 0.89 0.26 1",
)


@dataclass(frozen=True)
class LinkParameters:
    """One link of a planar chain and the joint driving it.

    The link frame has its origin on the joint axis (+z) and its x axis along the link; the next
    joint (or the end-effector) sits at ``(length, 0, 0)`` and the centre of mass at ``(com, 0, 0)``.

    Attributes:
        length: Distance from this joint to the next joint, or to the end-effector [m].
        mass: Link mass [kg].
        com: Distance from the joint to the centre of mass along the link [m].
        inertia: Moment of inertia about the z axis through the centre of mass [kg m²].
        torque_limit: Motor torque bound, ``|τ| ≤ torque_limit`` [N m].
        lower: Lower joint limit [rad] (measured by redqp, not enforced by the plant); ``None``
            with ``upper`` for a joint without a range (no limit at all).
        upper: Upper joint limit [rad], or ``None``.
    """

    length: float
    mass: float
    com: float
    inertia: float
    torque_limit: float
    lower: float | None
    upper: float | None

    def __post_init__(self) -> None:
        positive = {"length": self.length, "mass": self.mass, "inertia": self.inertia}
        positive["torque_limit"] = self.torque_limit
        for key, value in positive.items():
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"link {key} must be finite and positive, got {value}")
        if not math.isfinite(self.com):
            raise InputError(f"link com must be finite, got {self.com}")
        if self.lower is None and self.upper is None:
            return
        if self.lower is None or self.upper is None:
            raise InputError(f"link joint range needs both bounds or neither, got [{self.lower}, {self.upper}]")
        for key, value in {"lower": self.lower, "upper": self.upper}.items():
            if not math.isfinite(value):
                raise InputError(f"link {key} must be finite, got {value}")
        if self.lower >= self.upper:
            raise InputError(f"link joint range must satisfy lower < upper, got [{self.lower}, {self.upper}]")


def default_planar_links(n: int) -> tuple[LinkParameters, ...]:
    """Sensible links for an ``n``-link chain of total length 1 m.

    Each link is ``l = 1/n`` m long, a uniform rod (``com = l/2``, ``I = m l²/12``) whose linear
    density falls from 4 kg/m at the base to 2 kg/m at the tip. Every joint range is ±150°.
    The torque limit of joint ``i`` is three times its worst static gravity torque, reached with
    the chain stretched horizontally: ``τᵢ = 3 g Σ_{j≥i} mⱼ dᵢⱼ``, ``dᵢⱼ`` the horizontal distance
    from joint ``i`` to the centre of mass of link ``j``.

    Args:
        n: Number of links (and joints), at least 1.

    Returns:
        The ``n`` links, base first.
    """
    if n < 1:
        raise InputError(f"a planar chain needs at least 1 link, got {n}")
    length = _DEFAULT_TOTAL_LENGTH / n
    masses = [_DEFAULT_BASE_DENSITY * length * (1.0 - 0.5 * (i + 0.5) / n) for i in range(n)]
    coms = [i * length + 0.5 * length for i in range(n)]  # distance of each centre of mass from joint 1
    links = []
    for i in range(n):
        holding = sum(masses[j] * (coms[j] - i * length) for j in range(i, n))
        links.append(
            LinkParameters(
                length=length,
                mass=masses[i],
                com=0.5 * length,
                inertia=masses[i] * length**2 / 12.0,
                torque_limit=_DEFAULT_TORQUE_MARGIN * _STANDARD_GRAVITY * holding,
                lower=-_DEFAULT_RANGE,
                upper=_DEFAULT_RANGE,
            )
        )
    return tuple(links)


def _num(value: float) -> str:
    # repr round-trips exactly, so MuJoCo compiles the very doubles given here.
    return repr(float(value))


def _vec(*values: float) -> str:
    return " ".join(_num(v) for v in values)


def _range(link: LinkParameters) -> str:
    """The joint's ``range`` attribute (and a space), or nothing for a joint without a range."""
    if link.lower is None or link.upper is None:
        return ""
    return f'range="{_vec(link.lower, link.upper)}" '


def _link_body(index: int, link: LinkParameters, pos: float, inner: str, depth: int) -> str:
    pad = "  " * depth
    axial = _AXIAL_INERTIA_RATIO * link.inertia
    mark = _vec(_JOINT_MARK_RADIUS * _GEOM_RADIUS, _JOINT_MARK_HALF_LENGTH * _GEOM_RADIUS)
    return (
        f'{pad}<body name="link{index}" pos="{_vec(pos, 0, 0)}">\n'
        f'{pad}  <joint name="q{index}" type="hinge" axis="0 0 1" limited="false" '
        f"{_range(link)}"
        'damping="0" armature="0" frictionloss="0"/>\n'
        f'{pad}  <inertial pos="{_vec(link.com, 0, 0)}" mass="{_num(link.mass)}" '
        f'diaginertia="{_vec(axial, link.inertia, link.inertia)}"/>\n'
        f'{pad}  <geom type="capsule" fromto="{_vec(0, 0, 0, link.length, 0, 0)}" size="{_num(_GEOM_RADIUS)}" '
        f'contype="0" conaffinity="0" rgba="{LINK_RGBA[(index - 1) % len(LINK_RGBA)]}"/>\n'
        f'{pad}  <geom type="cylinder" size="{mark}" group="{DECORATION_GROUP}" '
        f'contype="0" conaffinity="0" rgba="{_JOINT_MARK_RGBA}"/>\n'
        f"{inner}"
        f"{pad}</body>\n"
    )


def planar_chain_xml(
    links: Sequence[LinkParameters],
    gravity: tuple[float, float, float] = VERTICAL_PLANE_GRAVITY,
    model_name: str = "planar_chain",
) -> str:
    """MJCF of a planar chain of hinge joints about +z, timestep 1 ms, contacts disabled.

    Link ``i`` gets an explicit ``<inertial>`` at ``(comᵢ, 0, 0)`` with principal inertia
    ``(0.1 Iᵢ, Iᵢ, Iᵢ)`` (``Izz = Iᵢ``; the other two satisfy the triangle inequality and do not
    affect planar motion). Geoms are visual only (``contype = conaffinity = 0``) and, with
    ``inertiafromgeom="false"``, add no mass: each link is a capsule of its own colour
    (:data:`LINK_RGBA`) and each joint axis a dark disc, so that a rendered video tells them apart.

    Args:
        links: The links, base first (at least one).
        gravity: Gravitational acceleration in the world frame [m/s²]; default ``(0, −9.81, 0)``.
        model_name: The MJCF ``model`` attribute.

    Returns:
        The MJCF document as a string.
    """
    if not links:
        raise InputError("a planar chain needs at least one link")
    n = len(links)
    inner = f'{"  " * (n + 2)}<site name="ee" pos="{_vec(links[-1].length, 0, 0)}" size="0.01"/>\n'
    for i in range(n - 1, -1, -1):
        pos = links[i - 1].length if i > 0 else 0.0
        inner = _link_body(i + 1, links[i], pos, inner, i + 2)
    motors = "".join(
        f'    <motor name="m{i + 1}" joint="q{i + 1}" gear="1" ctrllimited="true" '
        f'ctrlrange="{_vec(-link.torque_limit, link.torque_limit)}"/>\n'
        for i, link in enumerate(links)
    )
    return (
        f'<mujoco model="{model_name}">\n'
        '  <compiler angle="radian" inertiafromgeom="false"/>\n'
        f'  <option timestep="0.001" gravity="{_vec(*gravity)}">\n'
        '    <flag contact="disable"/>\n'
        "  </option>\n"
        "  <worldbody>\n"
        '    <geom name="base" type="cylinder" size="0.04 0.01" contype="0" conaffinity="0" rgba="0.3 0.3 0.3 1"/>\n'
        f"{inner}"
        "  </worldbody>\n"
        "  <actuator>\n"
        f"{motors}"
        "  </actuator>\n"
        "</mujoco>\n"
    )


def planar_chain(
    links_or_n: int | Sequence[LinkParameters],
    task: TaskSpace | None = None,
    gravity: tuple[float, float, float] = VERTICAL_PLANE_GRAVITY,
) -> RobotModel:
    """An ``n``-link planar chain as a :class:`RobotModel` named ``planar_<n>``.

    Args:
        links_or_n: The links, or a number of links for :func:`default_planar_links`.
        task: Task space; default the site position in the xy plane, ``PlanarPosition("xy")``.
        gravity: Gravitational acceleration [m/s²]; default ``(0, −9.81, 0)`` (vertical plane).

    Returns:
        The model, joints ``q1 … qn`` in order, end-effector site ``ee``.
    """
    links = default_planar_links(links_or_n) if isinstance(links_or_n, int) else tuple(links_or_n)
    name = f"planar_{len(links)}"
    xml = planar_chain_xml(links, gravity=gravity, model_name=name)
    return RobotModel.from_xml(xml, site="ee", task=task or PlanarPosition("xy"), name=name)
