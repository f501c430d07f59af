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
The distances and gradients of all simulations come from one
:class:`~redqp.collision.distance.BatchPairDistances`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from redqp.collision.distance import BatchPairDistances
from redqp.resolvers.qp.collision import ZERO_GRADIENT, CollisionLimit, rate_gain
from redqp.robots.model import RobotModel

FloatArray = NDArray[np.float64]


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

    def evaluate(self, q: FloatArray, sims: NDArray[np.intp], dt: float) -> tuple[FloatArray, FloatArray]:
        """``(G (B, p, n), h (B, p))`` at ``q`` (B, n) [rad] for control period ``dt`` [s]; rows of ``sims`` only.

        ``q`` must be finite in every row. The rows of the other simulations are those of an
        earlier call (or inactive).
        """
        limit = self.limit
        mocap = np.stack([r.data.mocap_pos for r in self.robots]) if self._mocap else None
        distances = self.distances
        distances.evaluate(q, sims, mocap)
        d = distances.distance[sims]
        near = d < limit.influence
        k = rate_gain(limit.form, limit.influence - limit.distance, limit.gain, limit.period or dt)
        h = d - limit.distance
        h *= k
        grad = distances.jacobian[sims]
        if self._relative is not None:
            n, v = distances.normal[sims], self._relative[sims]
            h += n[..., 0] * v[..., 0] + n[..., 1] * v[..., 1] + n[..., 2] * v[..., 2]  # ḋ_o = n̂ᵀ (v_{o,2} − v_{o,1})
        # separation required of a pair no joint can move apart: the pair must not close instead
        flat = np.einsum("bpn,bpn->bp", grad, grad) < ZERO_GRADIENT * ZERO_GRADIENT
        h = np.where(flat & (h < 0.0), 0.0, h)
        self.G[sims] = np.where(near[..., None], -grad, 0.0)
        self.h[sims] = np.where(near, h, np.inf)
        return self.G, self.h
