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

:class:`BatchPairDistances` evaluates the same pairs for ``B`` simulations of one model: the
kinematics of all of them in one :class:`mujoco.batch.Batch` pass, one ``mj_geomDistance`` per
simulation and pair, and the normals and Jacobians as array operations over the batch, by
``mj_jac``'s own formula (:func:`point_jacobians`).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import mujoco
import mujoco.batch
import numpy as np
from numpy.typing import NDArray

from redqp.collision.pairs import GeomPair
from redqp.errors import InputError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Below this |d| [m] the witness segment is too short to give a normal; the centres give it.
NORMAL_EPS = 1e-9
#: The flags of :class:`BatchPairDistances`'s kinematic copies: no contacts to detect.
_NO_CONTACT = int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)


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


def point_jacobians(cdof: FloatArray, com: FloatArray, points: FloatArray, moves: NDArray[np.bool_]) -> FloatArray:
    r"""Translational Jacobians of points fixed to bodies, by ``mj_jac``'s formula, over leading axes.

    For dof ``j`` with motion axis ``cdof_j = (ω_j, v_j)`` (MuJoCo's ``cdof``: rotation, then the
    velocity of the point at the root's subtree centre of mass ``c``), a point ``p`` moved by it
    has the velocity

    .. math::
        J_j(p) = v_j + \omega_j \times (p - c) \quad [\mathrm{m/rad}\ \text{or}\ \mathrm{m/m}],

    and zero for the dofs that do not move it; the cross product by components as ``mju_cross``
    (what ``mj_jac`` gives, to the bit).

    Args:
        cdof: (…, n, 6) the dofs' motion axes (the columns of the Jacobian).
        com: (…, k, 3) ``c`` of each point's root body [m].
        points: (…, k, 3) the points, world frame [m].
        moves: (k, n) which dofs move each point (:func:`dof_chain`).

    Returns:
        (…, k, n, 3): per point and dof, the point's velocity per unit dof velocity.
    """
    offset = (points - com)[..., :, None, :]  # (…, k, 1, 3)
    rot = cdof[..., None, :, :3]  # (…, 1, n, 3)
    a0, a1, a2 = rot[..., 0], rot[..., 1], rot[..., 2]
    b0, b1, b2 = offset[..., 0], offset[..., 1], offset[..., 2]
    jac = np.empty(np.broadcast_shapes(rot.shape, offset.shape))
    np.subtract(a1 * b2, a2 * b1, out=jac[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=jac[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=jac[..., 2])
    jac += cdof[..., None, :, 3:]
    return np.where(moves[..., None], jac, 0.0)


def pair_normals(distance: FloatArray, points: FloatArray, centres: FloatArray, cutoff: float) -> FloatArray:
    """The unit normals (…, p, 3) of pairs at ``distance`` (…, p) [m] with witness ``points`` (…, p, 2, 3).

    ``(p₂ − p₁)/d``, or the direction between the geoms' ``centres`` (…, p, 2, 3) when
    ``|d| ≤`` :data:`NORMAL_EPS` (module docstring); zero beyond ``cutoff``.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        normal = np.where(
            (np.abs(distance) <= NORMAL_EPS)[..., None],
            centres[..., 1, :] - centres[..., 0, :],
            (points[..., 1, :] - points[..., 0, :]) / distance[..., None],
        )
    n0, n1, n2 = normal[..., 0], normal[..., 1], normal[..., 2]
    normal /= np.maximum(np.sqrt(n0 * n0 + n1 * n1 + n2 * n2), 1e-300)[..., None]
    return np.where((distance < cutoff)[..., None], normal, 0.0)


def pair_gradients(
    normal: FloatArray, points: FloatArray, cdof: FloatArray, com: FloatArray, moves: NDArray[np.bool_]
) -> FloatArray:
    r"""``∂d/∂q = n̂ᵀ (J_p(p₂) − J_p(p₁))`` (…, p, n) [m/rad] of pairs (module docstring).

    Args:
        normal: (…, p, 3) the unit normals (zero beyond the cutoff: a zero row).
        points: (…, p, 2, 3) the witness points [m].
        cdof: (…, n, 6) the motion axes of the robot's dofs (MuJoCo's ``cdof``).
        com: (…, p, 2, 3) the subtree centre of mass of each witness point's root body [m].
        moves: (p, 2, n) which of the robot's dofs move each witness point (:func:`dof_chain`).
    """
    p, n = moves.shape[0], moves.shape[2]
    lead = points.shape[:-3]
    jac = point_jacobians(cdof, com.reshape(*lead, 2 * p, 3), points.reshape(*lead, 2 * p, 3), moves.reshape(2 * p, n))
    jac = jac.reshape(*lead, p, 2, n, 3)
    diff = jac[..., 1, :, :] - jac[..., 0, :, :]  # (…, p, n, 3)
    nx, ny, nz = (normal[..., None, c] for c in range(3))
    return nx * diff[..., 0] + ny * diff[..., 1] + nz * diff[..., 2]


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


class BatchPairDistances:
    """:class:`PairDistances` of fixed geom pairs for ``B`` simulations (module docstring).

    The kinematics (``mj_kinematics``, ``mj_comPos``) of every simulation run in one
    :class:`mujoco.batch.Batch` pass, each simulation on a copy of its own model without
    contacts (the position stage's collision detection is not needed: the pairs are measured
    directly); each simulation's geom frames are then copied into one scratch ``MjData`` for its
    ``mj_geomDistance`` calls on its own model, and :func:`pair_normals` and
    :func:`pair_gradients` run over the batch: the values a :class:`PairDistances` of each
    simulation's model gives at its ``q``, to the bit.

    Args:
        models: Each simulation's model, of one ``MjData`` layout (the pairs' geoms the same ids in all).
        pairs: The pairs (:func:`~redqp.collision.pairs.resolve_pairs`).
        dof_adr: The robot's dof addresses in ``qvel`` order of ``q`` (n,): the Jacobian's columns.
        qpos_adr: The robot's joint addresses in ``qpos`` (n,): where ``q`` is written.
        cutoff: ``distmax`` [m] > 0, as :class:`PairDistances`.

    Attributes (filled by :meth:`evaluate`, for the simulations it evaluates):
        distance: (B, p) signed distances [m].
        normal: (B, p, 3) unit normals (zero beyond the cutoff).
        jacobian: (B, p, n) ``∂d/∂q`` [m/rad] (zero beyond the cutoff).
    """

    def __init__(
        self, models: Sequence[mujoco.MjModel], pairs: Sequence[GeomPair], dof_adr: IntArray, qpos_adr: IntArray,
        cutoff: float,
    ) -> None:  # fmt: skip
        first = models[0]
        self.shape = PairDistances(first, pairs, dof_adr, cutoff)  # the checks, and the pairs' geoms and chains
        self.models = list(models)
        self.cutoff = float(cutoff)
        nsim, p, n = len(self.models), len(self.shape), len(self.shape.dof_adr)
        self._qpos_adr = np.asarray(qpos_adr, dtype=np.intp)
        self._geoms = [(int(g1), int(g2)) for g1, g2 in self.shape.geom_ids]
        copies: dict[int, mujoco.MjModel] = {}
        for model in self.models:
            if id(model) not in copies:
                kinematic = copies[id(model)] = copy.copy(model)
                kinematic.opt.disableflags |= _NO_CONTACT
        self._copies = copies  # (the batch reads them)
        self.batch = mujoco.batch.Batch(copies[id(first)], nsim, nthread=1)
        if len(copies) > 1:
            self.batch.set_models([copies[id(model)] for model in self.models])
        self._qpos = self.batch.bind("qpos")
        self._mocap = self.batch.bind("mocap_pos") if first.nmocap else None
        self._xpos, self._xmat = self.batch.bind("geom_xpos"), self.batch.bind("geom_xmat")
        self._cdof, self._com = self.batch.bind("cdof"), self.batch.bind("subtree_com")
        self._scratch = mujoco.MjData(first)
        self._fromto = np.zeros((nsim, p, 6))
        self._segments = [list(rows) for rows in self._fromto]
        self.points = self._fromto.reshape(nsim, p, 2, 3)
        self.distance = np.full((nsim, p), self.cutoff)
        self.normal = np.zeros((nsim, p, 3))
        self.jacobian = np.zeros((nsim, p, n))

    def __len__(self) -> int:
        return len(self.shape)

    def evaluate(self, q: FloatArray, sims: IntArray, mocap: FloatArray | None = None) -> None:
        """Fill :attr:`distance`, :attr:`normal` and :attr:`jacobian` of ``sims`` at ``q`` (B, n) [rad].

        ``q`` must be finite in every row (the other simulations' rows are stand-ins, evaluated
        but not read); ``mocap`` (B, nmocap, 3) [m] places the moving bodies (``None``: where
        they were). The rows of the simulations not in ``sims`` are left as they were.
        """
        self._qpos[:, self._qpos_adr] = q
        if mocap is not None and self._mocap is not None:
            self._mocap[:] = mocap
        self.batch.forward(stage=mujoco.mjtStage.mjSTAGE_POS)
        data, models, geoms, cutoff = self._scratch, self.models, self._geoms, self.cutoff
        xpos, xmat, batch_xpos, batch_xmat = data.geom_xpos, data.geom_xmat, self._xpos, self._xmat
        distance, segments = self.distance, self._segments
        for i in sims.tolist():
            xpos[:] = batch_xpos[i]
            xmat[:] = batch_xmat[i]
            model, rows = models[i], segments[i]
            for k, (g1, g2) in enumerate(geoms):
                distance[i, k] = mujoco.mj_geomDistance(model, data, g1, g2, cutoff, rows[k])
        if not geoms:
            return
        every = sims.size == distance.shape[0]
        pick = slice(None) if every else sims
        shape = self.shape
        d, points = distance[pick], self.points[pick]
        normal = pair_normals(d, points, self._xpos[pick][:, shape.geom_ids], cutoff)
        cdof = self._cdof[pick][:, shape.dof_adr]
        self.normal[pick] = normal
        self.jacobian[pick] = pair_gradients(normal, points, cdof, self._com[pick][:, shape.roots], shape.moves)
