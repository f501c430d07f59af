"""Task spaces: which end-effector coordinates the outer loop controls.

A task space maps the site's world position ``p`` (3,) and rotation ``R`` (3, 3), and the
site Jacobians ``Jp``, ``Jr`` (3, n), to the task coordinates ``x`` and the task Jacobian
``J`` (m, n), and defines the task error ``x̃ = x_d ⊖ x`` (m,).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import mujoco
import numpy as np
from numpy.typing import NDArray

from redqp.errors import InputError

FloatArray = NDArray[np.float64]

_AXES = {"x": 0, "y": 1, "z": 2}
#: The orientation norm of one position task's error (NaN: it has no orientation rows).
_NAN: FloatArray = np.array(np.nan)
_NAN.setflags(write=False)


class TaskSpace(ABC):
    """A choice of end-effector coordinates.

    Attributes:
        dim: Number of task rows ``m`` (rows of the task Jacobian).
        coord_dim: Length of the coordinate vector ``x`` (7 for a pose: position + quaternion).
        has_orientation: Whether the error ends in orientation rows (a rotation vector [rad]).
        position_rows: Number of task rows that are positions [m] (the others are angles [rad]):
            2 in a plane, 3 in space and for a pose. A product over the task rows, like the
            manipulability ``sqrt(det(J Jᵀ))``, carries ``m^position_rows``.
    """

    dim: int
    coord_dim: int
    name: ClassVar[str]
    has_orientation: ClassVar[bool] = False
    position_rows: ClassVar[int]

    @abstractmethod
    def coordinates(self, p: FloatArray, rot: FloatArray) -> FloatArray:
        """Task coordinates ``x`` (coord_dim,) from site position [m] and rotation matrix."""

    @abstractmethod
    def jacobian(self, jac_p: FloatArray, jac_r: FloatArray) -> FloatArray:
        """Task Jacobian ``J`` (m, n) from the site's positional and rotational Jacobians."""

    def error(self, x_d: FloatArray, x: FloatArray) -> FloatArray:
        """Task error ``x̃ = x_d ⊖ x`` (…, m) of coordinates (…, coord_dim): ``x_d − x`` unless overridden.

        Any leading batch axes are kept; overridden where coordinates are not a vector space.
        """
        return x_d - x

    def error_norms(self, err: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The task error's size in its own units, over any leading batch axes: ``(‖x̃_p‖ [m], ‖x̃_o‖ [rad])`` (…).

        Position tasks have position rows only: ``‖x̃_p‖ = ‖x̃‖`` and the orientation norm is NaN.

        Args:
            err: Task errors ``x̃`` (…, m) of :meth:`error`.
        """
        return np.sqrt(np.vecdot(err, err)), _NAN if err.ndim == 1 else np.full(err.shape[:-1], np.nan)

    def coordinates_stack(self, p: FloatArray, rot: FloatArray) -> FloatArray:
        """:meth:`coordinates` of a stack: positions (k, 3) [m] and rotations (k, 9) to (k, coord_dim)."""
        return np.stack([self.coordinates(p[k], rot[k]) for k in range(p.shape[0])])

    def jacobians(self, jac_p: FloatArray, jac_r: FloatArray) -> FloatArray:
        """:meth:`jacobian` of a stack: ``(k, 3, n)`` site Jacobians to ``(k, m, n)`` task Jacobians."""
        return np.stack([self.jacobian(jac_p[k], jac_r[k]) for k in range(jac_p.shape[0])])

    def describe(self) -> str:
        """Short human-readable name, e.g. ``planar(xy)``."""
        return self.name


class PlanarPosition(TaskSpace):
    """Position of the site in a coordinate plane: two rows, e.g. ``(x, y)`` for plane ``"xy"``."""

    name = "planar"
    position_rows = 2

    def __init__(self, plane: str = "xy") -> None:
        if len(plane) != 2 or any(c not in _AXES for c in plane) or plane[0] == plane[1]:
            raise InputError(
                f"planar task plane {plane!r} is invalid; allowed: two distinct letters of 'xyz', e.g. 'xy', 'xz', 'yz'"
            )
        self.plane = plane
        self.rows = np.array([_AXES[c] for c in plane])
        self.dim = 2
        self.coord_dim = 2
        # consecutive ascending axes ("xy", "yz") are a slice: cheaper than fancy indexing
        first = int(self.rows[0])
        self._slice = slice(first, first + 2) if self.rows[1] == first + 1 else None

    def coordinates(self, p: FloatArray, rot: FloatArray) -> FloatArray:
        if self._slice is not None:
            return p[self._slice].copy()
        return p[self.rows]

    def jacobian(self, jac_p: FloatArray, jac_r: FloatArray) -> FloatArray:
        if self._slice is not None:
            return jac_p[self._slice].copy()
        return jac_p[self.rows]

    def jacobians(self, jac_p: FloatArray, jac_r: FloatArray) -> FloatArray:
        return jac_p[:, self.rows]

    def coordinates_stack(self, p: FloatArray, rot: FloatArray) -> FloatArray:
        return p[:, self.rows]

    def describe(self) -> str:
        return f"planar({self.plane})"


class Position3D(TaskSpace):
    """3-D position of the site: three rows ``(x, y, z)`` [m]."""

    name = "position"
    position_rows = 3

    def __init__(self) -> None:
        self.dim = 3
        self.coord_dim = 3

    def coordinates(self, p: FloatArray, rot: FloatArray) -> FloatArray:
        return p.copy()

    def jacobian(self, jac_p: FloatArray, jac_r: FloatArray) -> FloatArray:
        return jac_p

    def jacobians(self, jac_p: FloatArray, jac_r: FloatArray) -> FloatArray:
        return jac_p.copy()

    def coordinates_stack(self, p: FloatArray, rot: FloatArray) -> FloatArray:
        return np.array(p, dtype=float)


class Pose(TaskSpace):
    """Full pose: position [m] and orientation, six task rows.

    Coordinates are ``x = (p, quat)`` with the unit quaternion ``(w, x, y, z)`` of the site frame
    in the world. The error is ``x̃ = (p_d − p, ω)`` where ``ω = log(R_d Rᵀ)`` [rad] is the
    rotation vector of ``R_d Rᵀ`` expressed in the world frame (the log map, from quaternions:
    ``mju_subQuat`` then a rotation to the world), so that ``J = [Jp; Jr]``, with ``Jr`` the
    world angular-velocity Jacobian, maps joint velocities to ``(ṗ, angular velocity)``. A pose
    reference's velocity is ``(ṗ_d, ω_d)`` (6,) with ``ω_d`` the world angular velocity.

    The exact derivative of the orientation error is ``ω̇ = J_l⁻¹(ω) (ω_d − E Jr q̇)`` with
    ``E = R_d Rᵀ = I + [ω]× + O(‖ω‖²)`` and the log map's Jacobian (the inverse left Jacobian of
    SO(3)) ``J_l⁻¹(ω) = I − ½[ω]× + O(‖ω‖²)``: both are the identity at zero error. The CLIK law
    ``J q̇ = ẋ_d + K x̃`` does not use them (it takes them as ``I``), so the closed-loop
    orientation error obeys ``ω̇ = −K ω`` up to terms ``O(‖ω‖ (‖ω_d‖ + ‖ω‖))``, of second order
    near the reference.
    """

    name = "pose"
    has_orientation = True
    position_rows = 3

    def __init__(self) -> None:
        self.dim = 6
        self.coord_dim = 7

    def coordinates(self, p: FloatArray, rot: FloatArray) -> FloatArray:
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot).reshape(9))
        return np.concatenate([p, quat])

    def jacobian(self, jac_p: FloatArray, jac_r: FloatArray) -> FloatArray:
        return np.vstack([jac_p, jac_r])

    def jacobians(self, jac_p: FloatArray, jac_r: FloatArray) -> FloatArray:
        return np.concatenate([jac_p, jac_r], axis=1)

    def error(self, x_d: FloatArray, x: FloatArray) -> FloatArray:
        if x.ndim > 1:  # a stack: each pose on its own (MuJoCo's quaternion functions take one)
            return np.stack([self.error(x_d[k], x[k]) for k in range(x.shape[0])])
        # mju_subQuat gives the rotation vector of qb⁻¹ qa in qb's frame; rotate it to the world.
        omega_local = np.empty(3)
        mujoco.mju_subQuat(omega_local, x_d[3:], x[3:])
        omega = np.empty(3)
        mujoco.mju_rotVecQuat(omega, omega_local, x[3:])
        return np.concatenate([x_d[:3] - x[:3], omega])

    def error_norms(self, err: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(‖p_d − p‖ [m], ‖ω‖ [rad])`` (…): the position rows and the rotation vector, apart."""
        p, w = err[..., :3], err[..., 3:]
        return np.sqrt(np.vecdot(p, p)), np.sqrt(np.vecdot(w, w))


def task_space_from_name(name: str, plane: str = "xy") -> TaskSpace:
    """Build a task space from its config name: ``planar``, ``position`` or ``pose``."""
    if name == "planar":
        return PlanarPosition(plane)
    if name == "position":
        return Position3D()
    if name == "pose":
        return Pose()
    raise InputError(f"unknown task space {name!r}; allowed: 'planar', 'position', 'pose'")
