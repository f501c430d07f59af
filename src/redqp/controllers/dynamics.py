"""Where the inner loop gets ``M(q)`` and ``C(q, q̇) q̇ + g(q)`` from.

A dynamics source is anything with ``mass_matrix(q)`` and ``bias(q, qd)``: the closed-form
model of the paper's arm (:class:`redqp.robots.paper_arm.AnalyticPaperArm`), a MuJoCo model of
the plant (:class:`redqp.robots.model.RobotModel`), or a MuJoCo model with perturbed parameters
(:func:`perturbed_model`). A source may also have ``passive_torque(q, qd)`` and
``implicit_damping()`` (the MuJoCo models: joint damping and springs, and the damping their
integrator treats implicitly), which the inner loop compensates.
"""

from __future__ import annotations

import copy
from typing import Protocol, runtime_checkable

import mujoco
import numpy as np
from numpy.typing import NDArray

from redqp.errors import InputError

FloatArray = NDArray[np.float64]


@runtime_checkable
class DynamicsSource(Protocol):
    """A rigid-body model of the arm, as used by the model-based inner loop."""

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """``M(q)`` [kg m²], shape (n, n)."""
        ...

    def bias(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """``C(q, q̇) q̇ + g(q)`` [N m], shape (n,)."""
        ...

    def gravity(self, q: FloatArray) -> FloatArray:
        """``g(q)`` [N m], shape (n,)."""
        ...


def perturbed_model(
    model: mujoco.MjModel,
    mass_scale: FloatArray | float = 1.0,
    inertia_scale: FloatArray | float = 1.0,
    com_scale: FloatArray | float = 1.0,
) -> mujoco.MjModel:
    """A copy of ``model`` whose bodies' inertial parameters are scaled.

    For every body b ≥ 1: ``m_b ← s_m,b m_b``, ``I_b ← s_I,b I_b`` (principal inertia) and
    ``c_b ← s_c,b c_b`` (centre of mass in the body frame). Scales are scalars or arrays of one
    entry per body (world excluded) and must be > 0. Everything else is the model's own, its
    joints' damping and springs included (the passive torques the inner loop compensates). The
    plant is never modified.
    """
    perturbed = copy.deepcopy(model)
    nb = model.nbody - 1
    scales = []
    for scale, what in ((mass_scale, "mass_scale"), (inertia_scale, "inertia_scale"), (com_scale, "com_scale")):
        arr = np.asarray(scale, dtype=float)
        if arr.ndim > 1 or (arr.ndim == 1 and arr.shape != (nb,)):
            raise InputError(f"{what} must be a scalar or have one entry per body ({nb}), got shape {arr.shape}")
        arr = np.broadcast_to(arr, (nb,))
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise InputError(f"{what} must be finite and > 0 for each of the {nb} bodies, got {arr.tolist()}")
        scales.append(arr)
    perturbed.body_mass[1:] *= scales[0]
    perturbed.body_inertia[1:] *= scales[1][:, None]
    perturbed.body_ipos[1:] *= scales[2][:, None]
    return perturbed
