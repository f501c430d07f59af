r"""The rows ``G v ≤ h`` of a collision limit for every simulation of a batch, with a fixed row count.

A run's :class:`~redqp.resolvers.qp.collision.CollisionLimit` gives one row per monitored pair
closer than its influence distance ``d_i`` and none for the others, so the number of rows of a
run's QP changes from step to step. :class:`BatchCollisionRows` gives every simulation one row
per pair: a pair within ``d_i`` gets the run's row,

.. math::
    -\frac{\partial d}{\partial q}\, v \;\le\; k\,(d - d_s) + \dot d_o ,

computed element for element as :meth:`~redqp.resolvers.qp.collision.CollisionLimit.rows`
computes it (the same rate gain ``k``, drift ``ḋ_o`` of moving obstacles and rule for rows
without a gradient), and a pair beyond ``d_i`` the row ``0 · v ≤ +∞``, which no ``v`` violates
and no solver can make active: a QP with those rows has the run's feasible set and solution.
The distances and gradients of all simulations come from one :class:`BatchPairDistances`.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import mujoco.batch
import numpy as np
from numpy.typing import NDArray

from redqp.batched.models import model_bytes, without_contacts_each
from redqp.collision.distance import BOUND_MARGIN, PairBounds, PairDistances, pair_gradients, pair_normals
from redqp.collision.pairs import GeomPair
from redqp.resolvers.qp.collision import CollisionLimit
from redqp.robots.model import RobotModel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


class BatchPairDistances:
    """:class:`~redqp.collision.distance.PairDistances` of fixed geom pairs for ``B`` simulations.

    The kinematics (``mj_kinematics``, ``mj_comPos``) of every simulation run in one
    :class:`mujoco.batch.Batch` pass, each simulation on its own model without contacts
    (:func:`~redqp.batched.models.without_contacts_each`: the pairs are measured directly); each
    simulation's geom frames are then copied into one scratch ``MjData`` for its
    ``mj_geomDistance`` calls on its own model, and the normals and gradients
    (:func:`~redqp.collision.distance.pair_normals`,
    :func:`~redqp.collision.distance.pair_gradients`) are computed over the batch: the values a
    ``PairDistances`` of each simulation's model gives at its ``q`` (the distances and normals
    to the bit, ``∂d/∂q`` to round-off). A pair whose lower bound (:class:`~redqp.collision.distance.PairBounds`) is
    past the cutoff by :data:`~redqp.collision.distance.BOUND_MARGIN` is at the cutoff without a
    call: ``mj_geomDistance`` returns the cutoff for it.

    Args:
        models: Each simulation's model, of one ``MjData`` layout (the pairs' geoms the same ids in all).
        pairs: The pairs (:func:`~redqp.collision.pairs.resolve_pairs`).
        dof_adr: The robot's dof addresses in ``qvel`` order of ``q`` (n,): the Jacobian's columns.
        qpos_adr: The robot's joint addresses in ``qpos`` (n,): where ``q`` is written.
        cutoff: ``distmax`` [m] > 0, as ``PairDistances``.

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
        #: The pairs on the first model (their checks, geoms and dof chains).
        self.reference = PairDistances(first, pairs, dof_adr, cutoff)
        self.models = list(models)
        self.cutoff = float(cutoff)
        nsim, p, n = len(self.models), len(self.reference), len(self.reference.dof_adr)
        self._qpos_adr = np.asarray(qpos_adr, dtype=np.intp)
        self._geoms = [(int(g1), int(g2)) for g1, g2 in self.reference.geom_ids]
        # the pairs' lower bounds: one geometry for all (else no pair is spared a call)
        ids = self.reference.geom_ids
        bounds = PairBounds(first, ids)
        self._bounds = bounds if all(bounds.fits(m) for m in self.models) else None
        #: Per simulation, the contact-free model its kinematics run on (:meth:`read_from`: another batch's).
        self.kinematic_models = without_contacts_each(self.models)
        batch = mujoco.batch.Batch(self.kinematic_models[0], nsim, nthread=1)
        if any(model is not self.kinematic_models[0] for model in self.kinematic_models):
            batch.set_models(self.kinematic_models)
        self._qpos = batch.bind("qpos")
        self._mocap = batch.bind("mocap_pos") if first.nmocap else None
        #: The batch of the kinematics' own pass (``None`` once :meth:`read_from` another).
        self.batch: mujoco.batch.Batch | None = batch
        self._bind(batch)
        self._scratch = mujoco.MjData(first)
        self._fromto = np.zeros((nsim, p, 6))
        self._segments = [list(rows) for rows in self._fromto]
        self.points = self._fromto.reshape(nsim, p, 2, 3)
        self.distance = np.full((nsim, p), self.cutoff)
        self.normal = np.zeros((nsim, p, 3))
        self.jacobian = np.zeros((nsim, p, n))

    def __len__(self) -> int:
        return len(self.reference)

    def _bind(self, batch: mujoco.batch.Batch) -> None:
        """Read the geom frames, ``cdof`` and subtree centres of mass from ``batch``'s outputs."""
        self._xpos, self._xmat = batch.bind("geom_xpos"), batch.bind("geom_xmat")
        self._frames = list(zip(self._xpos, self._xmat, strict=True))  # each simulation's geom frames (views)
        self._cdof, self._com = batch.bind("cdof"), batch.bind("subtree_com")

    def read_from(self, batch: mujoco.batch.Batch) -> None:
        """Take the kinematics from ``batch`` instead of a pass of its own.

        The caller runs ``batch``'s position stage (at least) at the ``q`` of each :meth:`evaluate`
        before the call, each simulation on a model equal to its :attr:`kinematic_models` in every
        field the kinematics read, with nothing that moves (no ``mocap`` bodies placed here).
        """
        self.batch = None
        self._bind(batch)

    def evaluate(self, q: FloatArray, sims: IntArray, mocap: FloatArray | None = None) -> None:
        """Fill :attr:`distance`, :attr:`normal` and :attr:`jacobian` of ``sims`` at ``q`` (B, n) [rad].

        ``q`` must be finite in every row (the other simulations' rows are stand-ins, evaluated
        but not read); ``mocap`` (B, nmocap, 3) [m] places the moving bodies (``None``: where
        they were). The rows of the simulations not in ``sims`` are left as they were.
        """
        if self.batch is not None:
            self._qpos[:, self._qpos_adr] = q
            if mocap is not None and self._mocap is not None:
                self._mocap[:] = mocap
            self.batch.forward(stage=mujoco.mjtStage.mjSTAGE_POS)
        geoms, cutoff, distance = self._geoms, self.cutoff, self.distance
        if not geoms:
            return
        pick = slice(None) if sims.size == distance.shape[0] else sims
        reference = self.reference
        xpos = self._xpos[pick]
        centres = xpos[:, reference.geom_ids]  # (s, p, 2, 3)
        if self._bounds is None:
            reached = np.ones(centres.shape[:2], dtype=bool)
        else:
            reached = self._bounds.lower(xpos) <= cutoff + BOUND_MARGIN
        at, pair = np.nonzero(reached)  # (the calls to make, by simulation)
        sim_ids = sims[at] if sims.size != distance.shape[0] else at
        data, models, frames, segments = self._scratch, self.models, self._frames, self._segments
        scratch_xpos, scratch_xmat = data.geom_xpos, data.geom_xmat
        geom_distance = mujoco.mj_geomDistance
        found = []
        last, model = -1, models[0]
        for i, k in zip(sim_ids.tolist(), pair.tolist(), strict=True):
            if i != last:  # (the simulation's geom frames, once for its calls)
                scratch_xpos[:], scratch_xmat[:] = frames[i]
                model, last = models[i], i
            g1, g2 = geoms[k]
            found.append(geom_distance(model, data, g1, g2, cutoff, segments[i][k]))
        rows = distance[pick]
        rows[:] = cutoff
        rows[at, pair] = found
        distance[pick] = rows
        d, points = distance[pick], self.points[pick]
        normal = pair_normals(d, points, centres, cutoff)
        cdof = self._cdof[pick][:, reference.dof_adr]
        self.normal[pick] = normal
        self.jacobian[pick] = pair_gradients(normal, points, cdof, self._com[pick][:, reference.roots], reference.moves)


def same_layout(models: Sequence[object]) -> bool:
    """Whether MuJoCo models have one ``MjData`` layout: equal sizes (their ``n…`` counts) and options' shapes.

    What :class:`~redqp.collision.distance.BatchPairDistances` needs to run each simulation
    on its own model in one batch.
    """
    first = models[0]
    names = [name for name in dir(first) if name.startswith("n") and isinstance(getattr(first, name), int)]
    sizes = [getattr(first, name) for name in names]
    return all(m is first or [getattr(m, name) for name in names] == sizes for m in models)


class BatchCollisionRows:
    """The rows of one collision limit (equal in every run) for ``B`` simulations (module docstring).

    Args:
        limits: Each simulation's limit, of equal :meth:`~redqp.identity.Identified.identity`.
        robots: The robot each is bound to (its run's controllers' model, which holds the
            scene's obstacles), of one layout (:func:`same_layout`).
    """

    def __init__(self, limits: Sequence[CollisionLimit], robots: Sequence[RobotModel]) -> None:
        first, robot = limits[0], robots[0]
        self.limit = first
        self.robots = list(robots)
        pairs = first.robot_pairs(robot)
        self.distances = BatchPairDistances(
            [r.mj_model for r in robots], pairs.pairs, robot.dof_adr, robot.qpos_adr, first.influence
        )
        nsim, p = len(robots), len(pairs)
        #: Rows per simulation (one per pair).
        self.count = p
        self._mocap = bool(robot.mj_model.nmocap)
        # per simulation and pair, v_{o,2} − v_{o,1} of its moving obstacles (None: nothing moves)
        self._relative: FloatArray | None = None
        if any(r.scene is not None and r.scene.moving for r in robots):
            bodies = robot.mj_model.geom_bodyid[np.array([(g.geom1, g.geom2) for g in pairs.pairs]).reshape(p, 2)]
            relative = np.zeros((nsim, p, 3))
            for i, r in enumerate(robots):
                if r.scene is not None and r.scene.moving:
                    velocity = r.scene.body_velocity()
                    relative[i] = velocity[bodies[:, 1]] - velocity[bodies[:, 0]]
            self._relative = relative
        self.G = np.zeros((nsim, p, robot.n))
        self.h = np.full((nsim, p), np.inf)

    def read_from(self, batch: mujoco.batch.Batch, models: Sequence[mujoco.MjModel]) -> bool:
        """Take the kinematics from ``batch``, whose simulation ``i`` runs on ``models[i]``, when that is exact.

        Exact when nothing moves (no ``mocap`` bodies) and each of ``models`` is equal, whole
        (:func:`~redqp.batched.models.model_bytes`), to its simulation's contact-free limit model:
        the caller then runs ``batch``'s position stage at the same ``q`` before each
        :meth:`evaluate` (:meth:`BatchPairDistances.read_from`). Returns whether it does.
        """
        distances = self.distances
        if self._mocap or len(models) != len(distances.kinematic_models):
            return False
        known: dict[tuple[int, int], bool] = {}
        for mine, theirs in zip(distances.kinematic_models, models, strict=True):
            key = (id(mine), id(theirs))
            if key not in known:
                known[key] = mine is theirs or model_bytes(mine) == model_bytes(theirs)
            if not known[key]:
                return False
        distances.read_from(batch)
        return True

    def evaluate(self, q: FloatArray, sims: NDArray[np.intp], dt: float) -> tuple[FloatArray, FloatArray]:
        """``(G (B, p, n), h (B, p))`` at ``q`` (B, n) [rad] for control period ``dt`` [s]; rows of ``sims`` only.

        ``q`` must be finite in every row. The rows of the other simulations are those of an
        earlier call (or inactive).
        """
        limit = self.limit
        mocap = np.stack([r.data.mocap_pos for r in self.robots]) if self._mocap else None
        distances = self.distances
        distances.evaluate(q, sims, mocap)
        pick = slice(None) if sims.size == len(self.robots) else sims
        d = distances.distance[pick]
        near = d < limit.influence
        grad = distances.jacobian[pick]
        drift = (  # ḋ_o = n̂ᵀ (v_{o,2} − v_{o,1})
            None if self._relative is None else np.einsum("bpc,bpc->bp", distances.normal[pick], self._relative[pick])
        )
        h = limit.bound(d, grad, drift, dt)
        self.G[pick] = np.where(near[..., None], -grad, 0.0)
        self.h[pick] = np.where(near, h, np.inf)
        return self.G, self.h
