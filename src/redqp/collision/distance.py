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

:func:`pair_normals` and :func:`pair_gradients` compute the normals and gradients of pairs for
any leading axes (:class:`~redqp.batched.collision.BatchPairDistances`: ``B`` simulations at once),
the gradients from ``mj_jac``'s formula.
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


def dof_chain(model: mujoco.MjModel, body: int) -> IntArray:
    """The dofs whose motion moves a point fixed to ``body``: its own and its ancestors', as ``mj_jac`` walks them.

    Bodies without dofs pass the question to their parent; the world body has none (empty).
    """
    while body and not model.body_dofnum[body]:
        body = int(model.body_parentid[body])
    dofs: list[int] = []
    if body:
        dof = int(model.body_dofadr[body] + model.body_dofnum[body] - 1)
        while dof >= 0:
            dofs.append(dof)
            dof = int(model.dof_parentid[dof])
    return np.array(dofs, dtype=np.intp)


def pair_normals(distance: FloatArray, points: FloatArray, centres: FloatArray, cutoff: float) -> FloatArray:
    """The unit normals (…, p, 3) of pairs at ``distance`` (…, p) [m] with witness ``points`` (…, p, 2, 3).

    ``(p₂ − p₁)/d``, or the direction between the geoms' ``centres`` (…, p, 2, 3) when
    ``|d| ≤`` :data:`NORMAL_EPS` (module docstring); zero beyond ``cutoff``.
    """
    touching = (np.abs(distance) <= NORMAL_EPS)[..., None]
    segment = points[..., 1, :] - points[..., 0, :]
    segment /= np.where(touching, 1.0, distance[..., None])
    normal = np.where(touching, centres[..., 1, :] - centres[..., 0, :], segment)
    n0, n1, n2 = normal[..., 0], normal[..., 1], normal[..., 2]
    normal /= np.maximum(np.sqrt(n0 * n0 + n1 * n1 + n2 * n2), 1e-300)[..., None]
    return np.where((distance < cutoff)[..., None], normal, 0.0)


def pair_gradients(
    normal: FloatArray, points: FloatArray, cdof: FloatArray, com: FloatArray, moves: NDArray[np.bool_]
) -> FloatArray:
    r"""``∂d/∂q = n̂ᵀ (J_p(p₂) − J_p(p₁))`` (…, p, n) [m/rad] of pairs (module docstring), over leading axes.

    ``mj_jac``'s translational Jacobian of a point ``p`` fixed to a body has, for each dof ``j``
    that moves it, the column ``J_j(p) = v_j + ω_j × (p − c)`` (``cdof_j = (ω_j, v_j)``: the
    dof's rotation, and the velocity of the point at the subtree centre of mass ``c`` of the
    body's root), and zero for the others. Dotted with ``n̂`` (``n̂ᵀ (ω × o) = ωᵀ (o × n̂)``),
    per pair and dof

    .. math::
        \frac{\partial d}{\partial q_j} = (m_{2j} - m_{1j})\, \hat n^T v_j
        + \omega_j^T \big(m_{2j}\, (p_2 - c_2) \times \hat n - m_{1j}\, (p_1 - c_1) \times \hat n\big),

    ``m_{kj}`` 1 when dof ``j`` moves ``p_k`` and 0 otherwise: the Jacobians' difference dotted
    with ``n̂``, to round-off, without forming the Jacobians.

    Args:
        normal: (…, p, 3) the unit normals (zero beyond the cutoff: a zero row).
        points: (…, p, 2, 3) the witness points [m].
        cdof: (…, n, 6) the motion axes of the robot's dofs (MuJoCo's ``cdof``).
        com: (…, p, 2, 3) the subtree centre of mass of each witness point's root body [m].
        moves: (p, 2, n) which of the robot's dofs move each witness point (:func:`dof_chain`).
    """
    offset = points - com  # (…, p, 2, 3)
    o0, o1, o2 = (offset[..., c, None] for c in range(3))  # (…, p, 2, 1)
    n0, n1, n2 = (normal[..., None, c, None] for c in range(3))  # (…, p, 1, 1)
    w0, w1, w2, v0, v1, v2 = (cdof[..., None, None, :, c] for c in range(6))  # (…, 1, 1, n)
    # ωⱼᵀ ((p − c) × n̂) per side, (…, p, 2, n), kept where dof j moves the side's point
    turn = w0 * (o1 * n2 - o2 * n1)
    turn += w1 * (o2 * n0 - o0 * n2)
    turn += w2 * (o0 * n1 - o1 * n0)
    turn *= moves
    grad = turn[..., 1, :] - turn[..., 0, :]
    push = v0 * n0 + v1 * n1 + v2 * n2  # n̂ᵀ vⱼ, (…, p, 1, n)
    grad += push[..., 0, :] * (moves[:, 1].astype(float) - moves[:, 0])
    return grad


#: How far past what a caller needs [m] a pair's lower bound (:class:`PairBounds`) must be for the
#: pair to be spared its ``mj_geomDistance`` call (far above the bound's round-off and the
#: accuracy of MuJoCo's convex distances).
BOUND_MARGIN = 1e-3
#: The geom fields :class:`PairBounds` reads.
_BOUND_FIELDS = ("geom_type", "geom_size", "geom_rbound")
#: Geom types whose bounding sphere (``geom_rbound`` about ``geom_xpos``) contains them (planes
#: and height fields have none).
_BOUNDED = (
    int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_ELLIPSOID),
    int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_MESH),
)  # fmt: skip


class PairBounds:
    r"""Lower bounds on the distances of geom pairs from bounding spheres, and how far a move can bring pairs closer.

    Each geom lies in its bounding sphere (radius ``r = geom_rbound`` about ``geom_xpos``), so
    every point of a pair is at least

    .. math::
        \underline d = \lVert c_2 - c_1 \rVert - r_1 - r_2 \quad [\mathrm{m}]

    apart (:meth:`lower`): the pair's signed distance is at least ``d̲`` (``−∞`` for a pair with a
    plane, a height field or another unbounded type). When a geom's frame moves from
    ``(c₀, R₀)`` to ``(c, R)``, each of its points ``c₀ + R₀ x`` (``|x| ≤ r``) goes to
    ``c + R x``, at most

    .. math::
        \delta = \lVert c - c_0 \rVert + r\, \lVert R - R_0 \rVert_F \quad [\mathrm{m}]

    away (``‖·‖₂ ≤ ‖·‖_F``), and a signed distance (the gap, or the depth of a penetration) changes
    by at most the sum ``δ₁ + δ₂`` of its two geoms' (:meth:`motion`): a distance known at one
    frame bounds it from below at the next. A few array operations over a whole batch, where
    ``mj_geomDistance`` is a call per simulation and pair: a pair whose bound is past what a
    caller needs (a cutoff, the smallest distance found) needs no call.

    Args:
        model: The geoms' model.
        geom_ids: (p, 2) the pairs' geoms.
    """

    def __init__(self, model: mujoco.MjModel, geom_ids: IntArray) -> None:
        self.geom_ids = ids = np.asarray(geom_ids, dtype=np.intp).reshape(-1, 2)
        self._geoms = {f: np.array(getattr(model, f)[ids]) for f in _BOUND_FIELDS}
        rbound, types = model.geom_rbound[ids], model.geom_type[ids]
        bounded = (np.isin(types, _BOUNDED) & (rbound > 0)).all(axis=1)
        #: (p,) ``r₁ + r₂`` [m] of the spheres, ``+inf`` for a pair with an unbounded geom.
        self.radius = np.where(bounded, rbound.sum(axis=1), np.inf)
        self._rbound = np.array(model.geom_rbound)  # (ngeom,) [m]
        # (ngeom, p): the sum of a pair's geoms' moves; (p,) +inf for a pair with an unbounded geom
        self._sides = np.zeros((model.ngeom, len(ids)))
        self._sides[ids[:, 0], np.arange(len(ids))] = 1.0
        self._sides[ids[:, 1], np.arange(len(ids))] = 1.0
        self._unbounded = np.where(bounded, 0.0, np.inf)

    def fits(self, model: mujoco.MjModel) -> bool:
        """Whether ``model``'s geoms of the pairs are those the bounds were made from (types, sizes, spheres)."""
        ids = self.geom_ids
        return all(np.array_equal(getattr(model, f)[ids], self._geoms[f]) for f in _BOUND_FIELDS)

    def lower(self, xpos: FloatArray) -> FloatArray:
        """``d̲`` (…, p) [m] of the bounding spheres for the geoms' centres ``xpos`` (…, ngeom, 3) [m]."""
        centre = xpos[..., self.geom_ids, :]  # (…, p, 2, 3)
        gap = centre[..., 1, :] - centre[..., 0, :]
        return np.sqrt(np.einsum("...c,...c->...", gap, gap)) - self.radius

    def motion(self, xpos: FloatArray, xmat: FloatArray, xpos0: FloatArray, xmat0: FloatArray) -> FloatArray:
        """``δ₁ + δ₂`` (…, p) [m]: how much closer the pairs can be at ``xpos``, ``xmat`` than at ``xpos0``, ``xmat0``.

        The geom frames (…, ngeom, 3) [m] and (…, ngeom, 9); ``+inf`` for a pair with an unbounded
        geom.
        """
        shift, turn = xpos - xpos0, xmat - xmat0
        moved = np.sqrt(np.einsum("...c,...c->...", shift, shift))
        moved += self._rbound * np.sqrt(np.einsum("...c,...c->...", turn, turn))
        return moved @ self._sides + self._unbounded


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
        #: (p, 2) the pairs' geoms, their bodies' roots, and (p, 2, n) the dofs that move each side
        self.geom_ids = np.array(self._geoms, dtype=np.intp).reshape(p, 2)
        self.roots = np.asarray(model.body_rootid[model.geom_bodyid[self.geom_ids]], dtype=np.intp).reshape(p, 2)
        self.moves = np.zeros((p, 2, n), dtype=bool)
        for k in range(p):
            for side in range(2):
                chain = dof_chain(model, int(model.geom_bodyid[self.geom_ids[k, side]]))
                self.moves[k, side] = np.isin(self.dof_adr, chain)
        self.distance = np.full(p, self.cutoff)
        # each pair's witness segment, written in place by mj_geomDistance (points is a view)
        self._fromto = np.zeros((p, 6))
        self._segments = list(self._fromto)
        self.points = self._fromto.reshape(p, 2, 3)
        self.normal = np.zeros((p, 3))
        self.jacobian = np.zeros((p, n))
        self._bodies = [(int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])) for g1, g2 in self._geoms]
        self._jac1, self._jac2 = np.zeros((3, model.nv)), np.zeros((3, model.nv))

    def __len__(self) -> int:
        return len(self.pairs)

    # Kept twin (3 of 3): the normals here are pair_normals' for one simulation, in scalar
    # arithmetic per pair: a run's collision limit evaluates 3-10 pairs per step, where numpy's
    # per-call cost would exceed the arithmetic (collision_limit_us is a bench key).
    # tests/test_batch_collision.py (the batched rows are each run's limit rows) holds them equal.
    def evaluate(self, data: mujoco.MjData, jacobian: bool = True) -> None:
        """Fill :attr:`distance`, :attr:`points`, :attr:`normal` (and :attr:`jacobian`) at ``data``.

        ``data`` must hold current kinematics (``mj_kinematics``; for the Jacobian also
        ``mj_comPos``, as ``mj_forward`` or the robot model's position stage leave it).
        """
        m, cutoff, segments, dofs = self.model, self.cutoff, self._segments, self.dof_adr
        jac1, jac2 = self._jac1, self._jac2
        for k, (g1, g2) in enumerate(self._geoms):
            segment = segments[k]
            dist = mujoco.mj_geomDistance(m, data, g1, g2, cutoff, segment)
            self.distance[k] = dist
            if dist >= cutoff:
                self.normal[k] = 0.0
                if jacobian:
                    self.jacobian[k] = 0.0
                continue
            p1, p2 = segment[:3], segment[3:]
            touching = abs(dist) <= NORMAL_EPS
            normal = data.geom_xpos[g2] - data.geom_xpos[g1] if touching else (p2 - p1) / dist
            normal /= max(math.sqrt(normal.dot(normal)), 1e-300)
            self.normal[k] = normal
            if jacobian:
                b1, b2 = self._bodies[k]
                mujoco.mj_jac(m, data, jac1, None, p1, b1)
                mujoco.mj_jac(m, data, jac2, None, p2, b2)
                self.jacobian[k] = normal @ (jac2[:, dofs] - jac1[:, dofs])

    def distances(self, data: mujoco.MjData) -> tuple[float, int]:
        """Fill :attr:`distance` alone (no witness points, normals or Jacobian); the smallest [m] and its pair.

        The audit's per-step call: one ``mj_geomDistance`` per pair and nothing else. The pair is
        the first of equal smallest distances, as :meth:`closest` (``(inf, −1)`` for no pairs).
        """
        m, cutoff, out = self.model, self.cutoff, self.distance
        smallest, closest = math.inf, -1
        for k, (g1, g2) in enumerate(self._geoms):
            dist = mujoco.mj_geomDistance(m, data, g1, g2, cutoff, None)
            out[k] = dist
            if dist < smallest:
                smallest, closest = dist, k
        return smallest, closest

    def closest(self) -> int:
        """Index of the pair with the smallest distance of the last :meth:`evaluate` (−1 for no pairs)."""
        return int(np.argmin(self.distance)) if len(self.pairs) else -1
