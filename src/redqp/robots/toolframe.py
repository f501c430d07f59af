"""The tool frame: which frame of an MJCF or URDF model the task controls, and loading such files.

A tool frame is a site, or a body's origin, optionally followed by a fixed offset expressed in
that frame. Every tool frame other than a plain site is compiled into the model as a site of its
own (:data:`TOOL_SITE`), so that forward kinematics, the Jacobian (``mj_jacSite``), the exact
``∂J/∂q`` of :meth:`~redqp.robots.model.RobotModel.jacobian_derivatives` and mink's frame task all
see one site, whatever the description.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from redqp.errors import InputError, ModelError, RedqpError
from redqp.robots.freeze import freeze, frozen_joints

FloatArray = NDArray[np.float64]

#: Name of the site added to a model for a tool frame that is not a plain site.
TOOL_SITE = "redqp_tool"

_IDENTITY_QUAT = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ToolFrame:
    """A site or a body's origin, then a fixed offset in that frame.

    The tool pose in the world is ``T = T_frame · (offset_quat, offset)``: position
    ``p = p_f + R_f · offset`` [m] and rotation ``R = R_f · R(offset_quat)``.

    Attributes:
        site: Name of a site (exclusive with ``body``).
        body: Name of a body, whose origin (not centre of mass) is the frame.
        offset: Translation [m] in the frame, (3,).
        offset_quat: Rotation of the tool relative to the frame, unit quaternion ``(w, x, y, z)``.
    """

    site: str | None = None
    body: str | None = None
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offset_quat: tuple[float, float, float, float] = _IDENTITY_QUAT

    def __post_init__(self) -> None:
        if (self.site is None) == (self.body is None):
            raise InputError("a tool frame needs exactly one of 'site' or 'body'")
        offset = np.asarray(self.offset, dtype=float)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise InputError(f"tool frame offset must be 3 finite numbers [m], got {list(self.offset)}")
        quat = np.asarray(self.offset_quat, dtype=float)
        if quat.shape != (4,) or not np.all(np.isfinite(quat)) or abs(np.linalg.norm(quat) - 1.0) > 1e-6:
            raise InputError(
                f"tool frame offset_quat must be a unit quaternion (w, x, y, z), got {list(self.offset_quat)}"
            )
        object.__setattr__(self, "offset", tuple(float(v) for v in offset))
        object.__setattr__(self, "offset_quat", tuple(float(v) for v in quat))

    @classmethod
    def of(cls, value: str | ToolFrame) -> ToolFrame:
        """A tool frame from a site name or a :class:`ToolFrame`."""
        return value if isinstance(value, ToolFrame) else cls(site=value)

    @property
    def is_plain_site(self) -> bool:
        """A site without offset: the model needs no extra site."""
        return self.site is not None and self.offset == (0.0, 0.0, 0.0) and self.offset_quat == _IDENTITY_QUAT

    def describe(self) -> str:
        """Short text, e.g. ``body 'wrist_3_link' + offset [0, 0, 0.1]``."""
        text = f"site {self.site!r}" if self.site is not None else f"body {self.body!r}"
        if self.offset != (0.0, 0.0, 0.0):
            text += f" + offset {list(self.offset)}"
        if self.offset_quat != _IDENTITY_QUAT:
            text += f" rotated by {list(self.offset_quat)}"
        return text

    def attach(self, spec: mujoco.MjSpec) -> str:
        """Add the tool site to ``spec`` (unless the frame is a plain site); the site's name.

        Raises:
            ModelError: The named site or body does not exist in the model.
        """
        if self.site is not None:
            sites = [s.name for s in spec.sites]
            if self.site not in sites:
                raise ModelError(f"site {self.site!r} not found in the MJCF model; available sites: {sites}")
            if self.is_plain_site:
                return self.site
            frame = spec.site(self.site)
            parent = frame.parent
            base_pos, base_quat = np.array(frame.pos, dtype=float), np.array(frame.quat, dtype=float)
            base_quat /= np.linalg.norm(base_quat)
        else:
            bodies = [b.name for b in spec.bodies if b.name and b.name != "world"]
            if self.body not in bodies:
                raise ModelError(f"body {self.body!r} not found in the model; available bodies: {bodies}")
            parent = spec.body(self.body)
            base_pos, base_quat = np.zeros(3), np.array(_IDENTITY_QUAT)
        if TOOL_SITE in [s.name for s in spec.sites]:
            raise ModelError(f"the model already has a site named {TOOL_SITE!r}, the name reserved for the tool frame")
        offset = np.empty(3)
        mujoco.mju_rotVecQuat(offset, np.asarray(self.offset), base_quat)
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, base_quat, np.asarray(self.offset_quat))
        parent.add_site(name=TOOL_SITE, pos=base_pos + offset, quat=quat)
        return TOOL_SITE


#: The URI scheme of ROS package paths (``package://PACKAGE/relative/path``) in URDF mesh names.
PACKAGE_SCHEME = "package://"


def package_search_dirs(source: Path, package_dirs: Sequence[str | Path] = ()) -> list[Path]:
    """Where ``package://`` paths of the file ``source`` are looked up, in order.

    ``package_dirs`` first (as given), then the file's own folder and each of its parents up to
    the filesystem root (a URDF in ``PACKAGE/urdf/`` finds its package two levels up).
    """
    own = source.resolve().parent
    return [Path(d) for d in package_dirs] + [own, *own.parents]


def resolve_package_path(uri: str, search: Sequence[Path]) -> Path | None:
    """The file a ``package://PACKAGE/REL`` path names, or ``None`` when no folder of ``search`` holds it.

    A folder ``D`` holds it as ``D/PACKAGE/REL`` (``D`` contains the package) or as ``D/REL`` when
    ``D`` is itself named ``PACKAGE``; the first match in ``search`` order wins.
    """
    package, _, rel = uri.removeprefix(PACKAGE_SCHEME).partition("/")
    for folder in search:
        for candidate in (folder / package / rel, folder / rel if folder.name == package else None):
            if candidate is not None and candidate.is_file():
                return candidate
    return None


def _resolve_packages(spec: mujoco.MjSpec, source: Path, package_dirs: Sequence[str | Path]) -> None:
    """Rewrite every ``package://`` mesh, texture, height field and skin file of ``spec`` to its path.

    Raises:
        ModelError: A ``package://`` path found in no folder; the message names the package and
            ``robot.package_dirs``.
    """
    search = package_search_dirs(source, package_dirs)
    for kind in ("meshes", "textures", "hfields", "skins"):
        for asset in getattr(spec, kind, ()):
            uri = str(asset.file)
            if not uri.startswith(PACKAGE_SCHEME):
                continue
            found = resolve_package_path(uri, search)
            if found is None:
                package = uri.removeprefix(PACKAGE_SCHEME).partition("/")[0]
                raise ModelError(
                    f"{uri!r} not found: no folder {package!r} (the package) holding it in "
                    f"{', '.join(str(d) for d in package_dirs) + ', ' if package_dirs else ''}the file's "
                    f"folder or its parents; allowed: robot.package_dirs: [FOLDER, ...] naming folders "
                    f"that contain {package}/ (or are it)"
                )
            asset.file = str(found)


def load_spec(source: str | Path, package_dirs: Sequence[str | Path] = ()) -> tuple[mujoco.MjSpec, str, str]:
    """Parse an MJCF or URDF file (or MJCF text starting with ``<``) into an :class:`mujoco.MjSpec`.

    URDF files are recognised by the ``.urdf`` extension; MuJoCo's compiler reads them (as fixed-
    base models). ``package://PACKAGE/REL`` asset paths (ROS packages, common in URDF) are
    resolved by :func:`resolve_package_path` over :func:`package_search_dirs`.

    Returns:
        The spec, the kind (``"MJCF"`` or ``"URDF"``) and a label (the file's stem, ``robot`` for text).

    Raises:
        ModelError: The file does not exist or cannot be parsed, or a package path is not found.
    """
    text = str(source)
    is_text = text.lstrip().startswith("<")
    kind = "URDF" if not is_text and text.lower().endswith(".urdf") else "MJCF"
    if not is_text and not Path(text).is_file():
        what = "is a directory, not a file" if Path(text).is_dir() else "does not exist"
        raise ModelError(f"{kind} file {text!r} {what}")
    try:
        spec = mujoco.MjSpec.from_string(text) if is_text else mujoco.MjSpec.from_file(text)
    except ValueError as exc:  # MuJoCo's parse errors
        raise ModelError(f"{kind} could not be compiled: {_missing_asset(str(exc).strip())}") from exc
    if not is_text:
        _resolve_packages(spec, Path(text), package_dirs)
    return spec, kind, "robot" if is_text else Path(text).stem


def compile_model(
    source: str | Path,
    tool: ToolFrame,
    joints: Sequence[str] | None = None,
    package_dirs: Sequence[str | Path] = (),
    edit: Callable[[mujoco.MjSpec], None] | None = None,
) -> tuple[mujoco.MjModel, str, str, tuple[str, ...]]:
    """Compile an MJCF or URDF file (or MJCF text starting with ``<``) with its tool site.

    The file is read by :func:`load_spec`. Plain-site tool frames compile the file unchanged;
    other tool frames add the site :data:`TOOL_SITE` through :class:`mujoco.MjSpec`. When
    ``joints`` is given, every other joint of the file is frozen (see :mod:`redqp.robots.freeze`).
    ``edit``, when given, edits the spec last (a scene's obstacles, see
    :func:`redqp.robots.scene.add_scene`).

    Returns:
        The model, the tool site's name, a label (the file's stem, ``robot`` for text) and the
        names of the frozen joints.

    Raises:
        ModelError: The file does not exist, does not compile (the message names a missing mesh
            file), or the tool frame is not in it.
    """
    spec, kind, label = load_spec(source, package_dirs)
    try:
        site = tool.attach(spec)
        model = spec.compile()
        frozen = () if joints is None else tuple(frozen_joints(model, joints))
        if frozen:
            freeze(spec, model, frozen)
            model = spec.compile()
        if edit is not None:
            edit(spec)
            model = spec.compile()
    except RedqpError:  # the edit's own message, as it is
        raise
    except ValueError as exc:  # MuJoCo's compile errors
        raise ModelError(f"{kind} could not be compiled: {_missing_asset(str(exc).strip())}") from exc
    return model, site, label, frozen


def _missing_asset(message: str) -> str:
    """MuJoCo's compiler message, led by the missing file's name when a mesh or asset could not be read."""
    marker = "Error opening file '"
    start = message.find(marker)
    if start < 0:
        return message
    name = message[start + len(marker) :].split("'", 1)[0]
    return f"missing mesh or asset file {name!r} ({message})"


def quat_from_rpy(rpy: ArrayLike) -> FloatArray:
    """Unit quaternion ``(w, x, y, z)`` of roll-pitch-yaw angles [rad] about fixed axes.

    ``R = R_z(yaw) R_y(pitch) R_x(roll)``: roll about world x first, then pitch about world y,
    then yaw about world z (the URDF ``rpy`` convention).
    """
    roll, pitch, yaw = np.asarray(rpy, dtype=float)
    quat = np.array(_IDENTITY_QUAT)
    for axis, angle in ((0, roll), (1, pitch), (2, yaw)):
        step = np.zeros(4)
        step[0] = np.cos(angle / 2)
        step[1 + axis] = np.sin(angle / 2)
        mujoco.mju_mulQuat(quat, step, quat.copy())
    return quat
