"""What a model file holds, as someone writing a run config for it needs to know (``redqp inspect``).

:func:`inspect_file` reads an MJCF or URDF file as :func:`~redqp.robots.toolframe.compile_model`
does for a run and :func:`inspect_robot` takes a built :class:`~redqp.robots.model.RobotModel`;
both give an :class:`Inspection`: the joints (type, range, continuous), the drive of each joint
the run controls (:mod:`redqp.robots.drive`: which actuator is kept, replaced or added, and its
torque bounds or "unbounded"), the sites, bodies, keyframes and cameras, the contacts MuJoCo
finds at the start (``mj_forward``'s ``data.contact``) and the tool's pose there.

The tool's orientation is given as the unit quaternion ``[w, x, y, z]`` of ``mju_mat2Quat`` and
as roll, pitch, yaw about the fixed world axes, ``R = R_z(yaw) R_y(pitch) R_x(roll)`` (the
convention of ``trajectory.orientation.rpy_deg`` and of
:func:`~redqp.robots.toolframe.quat_from_rpy`), in degrees.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from redqp.errors import InputError, ModelError
from redqp.robots.drive import JointDrive, joint_drives
from redqp.robots.model import RobotModel
from redqp.robots.toolframe import TOOL_SITE, ToolFrame, compile_model, load_spec

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class JointInfo:
    """One joint of the file.

    Attributes:
        name: The joint's name.
        type: ``hinge``, ``slide``, ``ball`` or ``free``.
        lower: Lower end of its range (hinge: [rad], slide: [m]); ``None`` without a range.
        upper: Upper end of its range; ``None`` without a range.
        controlled: Whether the run controls it (else it is frozen, see :mod:`redqp.robots.freeze`).
    """

    name: str
    type: str
    lower: float | None
    upper: float | None
    controlled: bool

    @property
    def continuous(self) -> bool:
        """A hinge without a range: no limit, no joint-limit cost, no QP bound."""
        return self.type == "hinge" and self.lower is None

    def describe(self) -> str:
        """``[-128.9, 128.9] deg``, ``continuous``, ``[0, 0.04] m`` or ``no range``."""
        if self.lower is None or self.upper is None:
            return "continuous" if self.continuous else "no range"
        if self.type == "hinge":
            return f"[{math.degrees(self.lower):.4g}, {math.degrees(self.upper):.4g}] deg"
        return f"[{self.lower:.4g}, {self.upper:.4g}] m"


@dataclass(frozen=True)
class Contact:
    """A contact MuJoCo finds at the start: two geoms (by name, else ``body/#index``) and their distance [m]."""

    geom1: str
    geom2: str
    distance: float

    def describe(self) -> str:
        """``'upper_arm' - 'table': 3.2 mm deep`` (``distance < 0``) or ``... 0.4 mm apart``."""
        depth = abs(self.distance) * 1e3
        return f"{self.geom1!r} - {self.geom2!r}: {depth:.3g} mm {'deep' if self.distance < 0 else 'apart'}"


@dataclass(frozen=True)
class Inspection:
    """What :func:`inspect_file` and :func:`inspect_robot` find (see the module docstring).

    Attributes:
        source: The file (or the run) inspected.
        timestep: The model's integration step [s].
        integrator: MuJoCo's integrator, e.g. ``implicitfast``.
        joints: Every joint of the model.
        drive: How each controlled joint is driven, in the order of ``q``; empty when refused.
        drive_error: Why the drive was refused (an actuator on a tendon, two on one joint, ...).
        sites: Site name → the body it is on (the run's own tool site left out).
        bodies: Body name → its parent's name (the world left out).
        keyframes: Keyframe name → the controlled joints' angles [rad].
        cameras: Camera name → the body it is on.
        contacts: The contacts at the start.
        start: How the start configuration was chosen, e.g. ``keyframe 'home'``.
        keyframe: The keyframe started at, if any.
        q: The controlled joints' angles at the start [rad].
        tool: The tool frame.
        tool_note: Why this tool frame (empty when it was asked for).
        tool_position: The tool's position at the start [m] (world frame).
        tool_quat: Its orientation, unit quaternion ``[w, x, y, z]`` with ``w >= 0``.
        removed: Joints of the file already frozen out of the model (a built run's; see
            :mod:`redqp.robots.freeze`), by name.
    """

    source: str
    timestep: float
    integrator: str
    joints: tuple[JointInfo, ...]
    drive: tuple[JointDrive, ...]
    drive_error: str | None
    sites: dict[str, str]
    bodies: dict[str, str]
    keyframes: dict[str, FloatArray]
    cameras: dict[str, str]
    contacts: tuple[Contact, ...]
    start: str
    keyframe: str | None
    q: FloatArray
    tool: ToolFrame
    tool_note: str
    tool_position: FloatArray
    tool_quat: FloatArray
    removed: tuple[str, ...] = ()

    @property
    def tool_rpy_deg(self) -> FloatArray:
        """Roll, pitch, yaw [deg] of the tool: ``R = R_z(yaw) R_y(pitch) R_x(roll)`` about fixed axes."""
        w, x, y, z = self.tool_quat
        return np.asarray(Rotation.from_quat([x, y, z, w]).as_euler("xyz", degrees=True))

    @property
    def controlled(self) -> list[str]:
        """The joints the run controls, in the order of ``q``."""
        return [j.name for j in self.joints if j.controlled]

    @property
    def unbounded(self) -> list[str]:
        """The controlled joints whose torque input has no bound."""
        return [d.joint for d in self.drive if not math.isfinite(d.limit)]

    def as_dict(self) -> dict[str, Any]:
        """Everything, JSON-ready: angles in degrees (``*_deg``), lengths in metres, torques in N m."""

        def bound(value: float | None, hinge: bool) -> float | None:
            return None if value is None else math.degrees(value) if hinge else value

        return {
            "source": self.source,
            "timestep": self.timestep,
            "integrator": self.integrator,
            "joints": [
                {
                    "name": j.name,
                    "type": j.type,
                    "range": None
                    if j.lower is None
                    else [bound(j.lower, j.type == "hinge"), bound(j.upper, j.type == "hinge")],
                    "range_unit": "deg" if j.type == "hinge" else "m",
                    "continuous": j.continuous,
                    "controlled": j.controlled,
                }
                for j in self.joints
            ],
            "frozen": [j.name for j in self.joints if not j.controlled] + list(self.removed),
            "drive": [d.as_record() for d in self.drive],
            "drive_error": self.drive_error,
            "unbounded_torques": self.unbounded,
            "sites": [{"name": name, "body": body} for name, body in self.sites.items()],
            "bodies": [{"name": name, "parent": parent} for name, parent in self.bodies.items()],
            "keyframes": {name: np.degrees(q).tolist() for name, q in self.keyframes.items()},
            "cameras": [{"name": name, "body": body} for name, body in self.cameras.items()],
            "contacts": [{"geom1": c.geom1, "geom2": c.geom2, "distance": c.distance} for c in self.contacts],
            "start": self.start,
            "q_deg": np.degrees(self.q).tolist(),
            "tool": {
                "frame": self.tool.describe(),
                "position": self.tool_position.tolist(),
                "quat": self.tool_quat.tolist(),
                "rpy_deg": self.tool_rpy_deg.tolist(),
            },
        }

    def text(self) -> str:
        """The inspection for a reader: one block per topic, names aligned, units given."""
        width = max((len(j.name) for j in self.joints), default=0)
        frozen = [j.name for j in self.joints if not j.controlled] + list(self.removed)
        lines = [f"{self.source}: timestep {self.timestep:g} s, integrator {self.integrator}", ""]
        lines.append(f"joints ({len(self.controlled)} controlled" + (f", {len(frozen)} frozen)" if frozen else ")"))
        for j in self.joints:
            role = "" if j.controlled else "  frozen (not in robot.joints)"
            lines.append(f"  {j.name:<{width}}  {j.type:<6} {j.describe()}{role}")
        if self.removed:
            lines.append(f"  frozen (not in robot.joints): {', '.join(self.removed)}")
        lines += ["", "drive (each controlled joint gets one torque input)"]
        if self.drive_error is not None:
            lines.append(f"  refused: {self.drive_error}")
        for d in self.drive:
            lines.append(f"  {d.describe()}")
        if self.unbounded:
            lines.append(
                f"  unbounded: {', '.join(self.unbounded)}: the plant never saturates them; bound them with "
                f"plant.torque_limits: [{len(self.drive)} numbers, N m, one per joint]"
            )
        chain = list(self.bodies)
        is_chain = all(self.bodies[b] == a for a, b in itertools.pairwise(chain))
        named = {
            "sites": ", ".join(f"{name} (on {body})" for name, body in self.sites.items()),
            "bodies": (" > " if is_chain else ", ").join(chain),
            "cameras": ", ".join(f"{name} (on {body})" for name, body in self.cameras.items()),
            "keyframes": "; ".join(f"{name} [{_degrees(q)}] deg" for name, q in self.keyframes.items()),
        }
        lines.append("")
        for title, items in named.items():
            lines += textwrap.wrap(
                items or "(none)", 110, initial_indent=f"{title + ':':<11}", subsequent_indent=" " * 11,
                break_on_hyphens=False,
            )  # fmt: skip
        lines += ["", f"start: {self.start}", f"  q [deg]         [{_degrees(self.q)}]"]
        lines += [
            f"tool: {self.tool.describe()}" + (f" ({self.tool_note})" if self.tool_note else ""),
            f"  position [m]    {_numbers(self.tool_position, 6)}",
            f"  quat [w,x,y,z]  {_numbers(self.tool_quat, 6)}",
            f"  rpy [deg]       {_numbers(np.round(self.tool_rpy_deg, 4), 7)}"
            "  (R = Rz(yaw) Ry(pitch) Rx(roll), fixed axes)",
            f"contacts at the start: {self._contacts()}",
        ]
        return "\n".join(lines) + "\n"

    def _contacts(self) -> str:
        """Each pair of geoms in contact once, at its deepest point, with its number of points."""
        pairs: dict[tuple[str, str], list[Contact]] = {}
        for contact in self.contacts:
            pairs.setdefault((contact.geom1, contact.geom2), []).append(contact)
        shown = [
            min(group, key=lambda c: c.distance).describe() + (f" ({len(group)} points)" if len(group) > 1 else "")
            for group in pairs.values()
        ]
        return "; ".join(shown) if shown else "none"

    def starter(self, mjcf: str, radius: float = 0.05) -> str:
        """A run config to start from: this file and tool, the start, and a circle through the tool.

        The circle of ``radius`` [m] lies in the vertical y-z plane and starts at the tool's
        position (its centre ``p − radius·ŷ``), one turn per 2 s; pose tasks hold the tool's
        orientation at the start (the default without ``trajectory.orientation``).
        """
        tool = self.tool
        frame = f"site: {tool.site}" if tool.site is not None else f"body: {tool.body}"
        if tool.offset != (0.0, 0.0, 0.0):
            frame += f", offset: {list(tool.offset)}"
        if tool.offset_quat != (1.0, 0.0, 0.0, 0.0):
            frame += f", offset_quat: {list(tool.offset_quat)}"
        centre = self.tool_position - radius * np.array([0.0, 1.0, 0.0])
        initial = f"{{keyframe: {self.keyframe}}}" if self.keyframe else f"{{q_deg: [{_degrees(self.q)}]}}"
        if any(not j.controlled for j in self.joints):  # the others are frozen
            frame += f", joints: [{', '.join(self.controlled)}]"
        lines = [
            f"robot: {{mjcf: {mjcf}, {frame}, task: position}}   # or task: pose",
            f"initial: {initial}",
            f"trajectory: {{type: circle, center: {_numbers(centre, 9)}, radius: {radius:g}, period: 2.0, "
            "axes: [[0, 1, 0], [0, 0, 1]]}",
            f"control_period: {self.timestep:g}   # the file's timestep, or a whole multiple of it",
            "duration: 4.0",
        ]
        if self.unbounded:
            lines.append(
                f"# plant: {{torque_limits: [{len(self.drive)} bounds, N m]}}   # the file leaves some unbounded"
            )
        return "\n".join(lines) + "\n"


def _numbers(values: FloatArray, digits: int) -> str:
    """``[0.456665, -0.0486499, 0.433724]``: ``digits`` significant digits, ``-0`` written ``0``."""
    return "[" + ", ".join(f"{v + 0.0:.{digits}g}" for v in np.where(np.abs(values) < 1e-12, 0.0, values)) + "]"


def _degrees(q: FloatArray) -> str:
    """Angles [rad] as degrees, to 4 significant digits."""
    return ", ".join(f"{v + 0.0:.4g}" for v in np.where(np.abs(q) < 1e-12, 0.0, np.degrees(q)))


def _name(model: mujoco.MjModel, kind: mujoco.mjtObj, index: int) -> str:
    return mujoco.mj_id2name(model, kind, index) or ""


def _geom(model: mujoco.MjModel, geom: int) -> str:
    """A geom's name, else ``body/#k`` (its body's name and its index in the model)."""
    return _name(model, mujoco.mjtObj.mjOBJ_GEOM, geom) or (
        f"{_name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[geom])) or 'world'}/#{geom}"
    )


def _joints(model: mujoco.MjModel, controlled: Sequence[str]) -> tuple[JointInfo, ...]:
    out = []
    for j in range(model.njnt):
        lo, hi = (float(v) for v in model.jnt_range[j])
        has_range = hi > lo  # as RobotModel: a range is an interval, whether or not the plant enforces it
        name = _name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        out.append(
            JointInfo(
                name,
                mujoco.mjtJoint(int(model.jnt_type[j])).name.removeprefix("mjJNT_").lower(),
                lo if has_range else None,
                hi if has_range else None,
                name in controlled,
            )
        )
    return tuple(out)


def _on_body(model: mujoco.MjModel, kind: mujoco.mjtObj, count: int, body_of: NDArray[np.integer]) -> dict[str, str]:
    """Name → the name of the body it is on, for sites or cameras (unnamed ones as ``#k``)."""
    out = {}
    for k in range(count):
        name = _name(model, kind, k) or f"#{k}"
        if name != TOOL_SITE:
            out[name] = _name(model, mujoco.mjtObj.mjOBJ_BODY, int(body_of[k])) or "world"
    return out


def inspect_model(
    model: mujoco.MjModel,
    qpos: FloatArray,
    tool_site: str,
    controlled: Sequence[str],
    drive: tuple[JointDrive, ...] | ModelError,
    start: tuple[str, str | None],
    tool: tuple[ToolFrame, str],
    source: str,
) -> Inspection:
    """The :class:`Inspection` of ``model`` at the full configuration ``qpos`` (``mj_forward``).

    Args:
        model: The compiled model, with the tool's site.
        qpos: The start configuration, (model.nq,) in MuJoCo's units.
        tool_site: The site of the tool frame.
        controlled: The joints the run controls, in the order of ``q``.
        drive: Their drives, or the error refusing them.
        start: How ``qpos`` was chosen (for the reader), and the keyframe if it is one.
        tool: The tool frame and why it was chosen (empty: asked for).
        source: The file or run inspected.
    """
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    site = model.site(tool_site).id
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, data.site_xmat[site])
    quat *= -1.0 if quat[0] < 0 else 1.0  # q and −q are one rotation: the one with w >= 0
    ids = [model.joint(name).id for name in controlled]
    adr = model.jnt_qposadr[ids]
    contacts = tuple(
        Contact(_geom(model, int(c.geom1)), _geom(model, int(c.geom2)), float(c.dist))
        for c in data.contact[: data.ncon]
    )
    body = mujoco.mjtObj.mjOBJ_BODY
    bodies = {
        _name(model, body, b) or f"#{b}": _name(model, body, int(model.body_parentid[b])) or "world"
        for b in range(1, model.nbody)
    }
    return Inspection(
        source=source,
        timestep=float(model.opt.timestep),
        integrator=mujoco.mjtIntegrator(model.opt.integrator).name.removeprefix("mjINT_").lower(),
        joints=_joints(model, controlled),
        drive=() if isinstance(drive, ModelError) else drive,
        drive_error=str(drive) if isinstance(drive, ModelError) else None,
        sites=_on_body(model, mujoco.mjtObj.mjOBJ_SITE, model.nsite, model.site_bodyid),
        bodies=bodies,
        keyframes={model.key(k).name or f"#{k}": model.key_qpos[k][adr].copy() for k in range(model.nkey)},
        cameras=_on_body(model, mujoco.mjtObj.mjOBJ_CAMERA, model.ncam, model.cam_bodyid),
        contacts=contacts,
        start=start[0],
        keyframe=start[1],
        q=data.qpos[adr].copy(),
        tool=tool[0],
        tool_note=tool[1],
        tool_position=data.site_xpos[site].copy(),
        tool_quat=quat,
    )


def default_tool(model: mujoco.MjModel) -> tuple[ToolFrame, str]:
    """The tool frame :func:`inspect_file` shows when none is asked for, and why.

    The file's site ``ee`` if it has one, else its only site, else its last site; without sites,
    the body carrying the last hinge joint, followed down through a single child body without
    joints (a flange or hand welded to it).
    """
    sites = [model.site(k).name for k in range(model.nsite) if model.site(k).name]
    if "ee" in sites:
        return ToolFrame(site="ee"), "the site 'ee'"
    if sites:
        return ToolFrame(site=sites[-1]), "the file's only site" if len(sites) == 1 else "the file's last site"
    hinges = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    if not hinges:
        raise ModelError("the model has no hinge joint; a robot needs at least one")
    body = int(model.jnt_bodyid[hinges[-1]])
    while True:
        children = [b for b in range(model.nbody) if b != body and model.body_parentid[b] == body]
        welded = [b for b in children if model.body_jntnum[b] == 0]
        if len(welded) != 1:
            break
        body = welded[0]
    return ToolFrame(body=model.body(body).name), "no site in the file: the last body of the chain"


def inspect_file(
    path: str | Path,
    tool: ToolFrame | None = None,
    joints: Sequence[str] | None = None,
    keyframe: str | None = None,
    q_deg: Sequence[float] | None = None,
    package_dirs: Sequence[str | Path] = (),
) -> Inspection:
    """Inspect an MJCF or URDF file at a keyframe, at given angles, or at its ``qpos0``.

    Args:
        path: The file.
        tool: The tool frame; default :func:`default_tool`.
        joints: The joints a run would control (``robot.joints``); default: every hinge joint,
            the others frozen.
        keyframe: Start at this keyframe (exclusive with ``q_deg``).
        q_deg: Start at these angles of the controlled joints [deg], the others at ``qpos0``.
        package_dirs: As ``robot.package_dirs``.

    Raises:
        ModelError: The file does not load, or the tool frame or a joint is not in it.
        InputError: An unknown keyframe, or ``q_deg`` of the wrong length.
    """
    spec, kind, _ = load_spec(path, package_dirs)
    try:
        bare = spec.compile()
    except ValueError as exc:  # MuJoCo's message, on one line
        raise ModelError(f"{kind} could not be compiled: {' '.join(str(exc).split())}") from exc
    tool, note = (tool, "") if tool is not None else default_tool(bare)
    model, site, _, _ = compile_model(path, tool, None, package_dirs)
    every = [model.joint(j).name for j in range(model.njnt)]
    hinges = [name for j, name in enumerate(every) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    names = list(joints) if joints is not None else hinges
    unknown = [name for name in names if name not in every]
    if unknown:
        raise ModelError(f"joints {unknown} not found in the model; available joints: {every}")
    drive: tuple[JointDrive, ...] | ModelError
    others = [name for name in names if name not in hinges]
    try:
        if others:  # as RobotModel refuses them
            raise ModelError(
                f"joint {others[0]!r} is not a hinge; only hinge joints are controlled: leave it out of "
                "robot.joints (it is then frozen)"
            )
        driven, *_ = compile_model(path, tool, names if len(names) < model.njnt else None, package_dirs)
        drive = joint_drives(driven, [driven.joint(n).id for n in names], names)
    except ModelError as exc:
        drive = exc
    qpos, start = _start(model, names, keyframe, q_deg)
    note = f"{note}; --site or --body for another" if note else ""
    return inspect_model(model, qpos, site, names, drive, (start, keyframe), (tool, note), str(path))


def _start(
    model: mujoco.MjModel, controlled: Sequence[str], keyframe: str | None, q_deg: Sequence[float] | None
) -> tuple[FloatArray, str]:
    """The start ``qpos`` and its description: a keyframe, ``q_deg`` over ``qpos0``, or ``qpos0``."""
    if keyframe is not None:
        names = [model.key(k).name for k in range(model.nkey)]
        if keyframe not in names:
            raise InputError(f"--keyframe {keyframe!r}: no such keyframe; available keyframes: {names}")
        return model.key_qpos[names.index(keyframe)].copy(), f"keyframe {keyframe!r}"
    qpos = model.qpos0.copy()
    if q_deg is None:
        return qpos, "qpos0, the file's reference configuration (--keyframe NAME or --q-deg for another)"
    if len(q_deg) != len(controlled):
        raise InputError(
            f"--q-deg has {len(q_deg)} angles; allowed: one per controlled joint, {len(controlled)}: {list(controlled)}"
        )
    qpos[model.jnt_qposadr[[model.joint(n).id for n in controlled]]] = np.radians(q_deg)
    return qpos, "--q-deg"


def inspect_robot(
    robot: RobotModel,
    q: FloatArray,
    drive: tuple[JointDrive, ...],
    start: tuple[str, str | None],
    tool: ToolFrame,
    source: str,
) -> Inspection:
    """Inspect a built robot (a run's controller model) at its joint angles ``q`` [rad].

    Frozen joints are gone from a built robot's model (:mod:`redqp.robots.freeze`): its joints
    are the controlled ones.
    """
    qpos = robot.mj_model.qpos0.copy()
    qpos[robot.qpos_adr] = robot.check_q(q, "q")
    found = inspect_model(robot.mj_model, qpos, robot.site, robot.joint_names, drive, start, (tool, ""), source)
    return dataclasses.replace(found, removed=robot.frozen_joints)


__all__ = ["Contact", "Inspection", "JointInfo", "default_tool", "inspect_file", "inspect_model", "inspect_robot"]
