r"""Signed distances of geom pairs, their witness points, normals and Jacobians, from MuJoCo.

For each pair ``(g₁, g₂)``, ``mujoco.mj_geomDistance(m, d, g₁, g₂, distmax, fromto)`` returns the
smallest signed distance ``d`` [m] between the two geoms (negative: the penetration depth) and the
witness segment ``fromto = [p₁, p₂]``, ``p₁`` on (or, penetrating, in) ``g₁`` and ``p₂`` on ``g₂``;
pairs farther apart than ``distmax`` (the ``cutoff``) return ``distmax``. MuJoCo evaluates
primitive pairs with its collision functions run with margin ``distmax`` and general convex pairs
(meshes) with its GJK/EPA; either way ``p₂ − p₁ = d n̂`` with ``n̂`` the unit normal along which the
distance grows when ``g₂`` moves away from ``g₁``. ``n̂`` is read as ``(p₂ − p₁)/d``; when ``|d|``
is below :data:`NORMAL_EPS` (touching), as the direction between the geoms' centres.

The distance's gradient in the robot's joint angles, with ``p₁`` fixed to ``g₁``'s body and
``p₂`` to ``g₂``'s (the first-order variation of a smooth distance: the witness points' own motion
along the surfaces is second order),

.. math::
    \frac{\partial d}{\partial q} = \hat n^\top \big(J_p(p_2;\ b_2) - J_p(p_1;\ b_1)\big)
    \quad [\mathrm{m/rad}],

with ``J_p(p; b)`` the translational Jacobian of the point ``p`` attached to body ``b``
(``mujoco.mj_jac``), restricted to the robot's dofs ``dof_adr``. A pair beyond the cutoff gets a
zero row: it is outside every constraint's influence.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np
from numpy.typing import NDArray

from redqp.collision.pairs import GeomPair
from redqp.errors import InputError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Below this |d| [m] the witness segment is too short to give a normal; the centres give it.
NORMAL_EPS = 1e-9


class PairDistances:
    """Evaluates signed distances (and their Jacobians) of fixed geom pairs on an ``MjData``.

    Args:
        model: The model the pairs' geom ids refer to.
        pairs: The pairs (:func:`~redqp.collision.pairs.resolve_pairs`).
        dof_adr: The robot's dof addresses in ``qvel`` order of ``q`` (n,): the Jacobian's columns.
        cutoff: ``distmax`` [m] > 0: pairs farther apart report ``cutoff`` and a zero Jacobian row.

    Attributes (filled by :meth:`evaluate`):
        distance: (p,) signed distances [m].
        points: (p, 2, 3) witness points on geom1 and geom2, world frame [m].
        normal: (p, 3) unit normals (see the module docstring).
        jacobian: (p, n) ``∂d/∂q`` [m/rad].
    """

    def __init__(self, model: mujoco.MjModel, pairs: Sequence[GeomPair], dof_adr: IntArray, cutoff: float) -> None:
        if not np.isfinite(cutoff) or cutoff <= 0:
            raise InputError(f"distance cutoff must be finite and > 0 [m], got {cutoff}")
        for pair in pairs:
            for geom in (pair.geom1, pair.geom2):
                if not 0 <= geom < model.ngeom:
                    raise InputError(f"geom id {geom} of pair {pair.label} is not in the model (ngeom {model.ngeom})")
        self.model = model
        self.pairs = tuple(pairs)
        self.dof_adr = np.asarray(dof_adr, dtype=np.intp)
        self.cutoff = float(cutoff)
        p, n = len(self.pairs), len(self.dof_adr)
        self._geoms = [(pair.geom1, pair.geom2) for pair in self.pairs]
        self._bodies = [(int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])) for g1, g2 in self._geoms]
        self.distance = np.full(p, self.cutoff)
        self.points = np.zeros((p, 2, 3))
        self.normal = np.zeros((p, 3))
        self.jacobian = np.zeros((p, n))
        self._fromto = np.zeros(6)
        self._jac1 = np.zeros((3, model.nv))
        self._jac2 = np.zeros((3, model.nv))

    def __len__(self) -> int:
        return len(self.pairs)

    def evaluate(self, data: mujoco.MjData, jacobian: bool = True) -> None:
        """Fill :attr:`distance`, :attr:`points`, :attr:`normal` (and :attr:`jacobian`) at ``data``.

        ``data`` must hold current kinematics (``mj_kinematics``; for the Jacobian also
        ``mj_comPos``, as ``mj_forward`` or the robot model's position stage leave it).
        """
        m = self.model
        fromto = self._fromto
        for k, (g1, g2) in enumerate(self._geoms):
            dist = mujoco.mj_geomDistance(m, data, g1, g2, self.cutoff, fromto)
            self.distance[k] = dist
            p1, p2 = fromto[:3], fromto[3:]
            self.points[k, 0] = p1
            self.points[k, 1] = p2
            if dist >= self.cutoff:
                self.normal[k] = 0.0
                if jacobian:
                    self.jacobian[k] = 0.0
                continue
            touching = abs(dist) <= NORMAL_EPS
            normal = data.geom_xpos[g2] - data.geom_xpos[g1] if touching else (p2 - p1) / dist
            normal /= max(math.sqrt(normal.dot(normal)), 1e-300)
            self.normal[k] = normal
            if jacobian:
                b1, b2 = self._bodies[k]
                mujoco.mj_jac(m, data, self._jac1, None, self.points[k, 0], b1)
                mujoco.mj_jac(m, data, self._jac2, None, self.points[k, 1], b2)
                self.jacobian[k] = normal @ (self._jac2[:, self.dof_adr] - self._jac1[:, self.dof_adr])

    def distances(self, data: mujoco.MjData) -> float:
        """Fill :attr:`distance` alone (no witness points, normals or Jacobian); the smallest [m].

        The audit's per-step call: one ``mj_geomDistance`` per pair and nothing else (``inf`` for
        no pairs).
        """
        m, cutoff, out = self.model, self.cutoff, self.distance
        smallest = math.inf
        for k, (g1, g2) in enumerate(self._geoms):
            dist = mujoco.mj_geomDistance(m, data, g1, g2, cutoff, None)
            out[k] = dist
            if dist < smallest:
                smallest = dist
        return smallest

    def closest(self) -> int:
        """Index of the pair with the smallest distance of the last :meth:`evaluate` (−1 for no pairs)."""
        return int(np.argmin(self.distance)) if len(self.pairs) else -1
