"""A site's task Jacobian on a chain of hinge joints, and its exact partial derivatives ``∂J/∂q``.

They need only the joints' world axes and anchors and the site position, which MuJoCo's
position stage leaves in ``MjData``, and which joints lie on the path from the root to each
other joint and to the site: the constant masks built once by :class:`JacobianDerivatives`.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from redqp.robots.taskspace import TaskSpace

FloatArray = NDArray[np.float64]


class JacobianDerivatives:
    """``∂J/∂q_k`` for the hinge joints ``joint_ids`` (dofs ``dof_adr``) and the site ``site_id``.

    For hinge joints with world axes ``z_i`` through anchors ``a_i`` and site position ``p``, the
    positional column is ``z_i × (p − a_i)``; its derivative with respect to ``q_k`` is
    ``z_k × (z_i × (p − a_i))`` when joint k precedes (or is) joint i on the chain, and
    ``z_i × (z_k × (p − a_k))`` when it follows. The rotational column ``z_i`` has derivative
    ``z_k × z_i`` when k strictly precedes i, else 0. A joint off the path from the root to the
    site moves nothing the task sees: its columns and derivatives are 0.
    """

    def __init__(self, model: mujoco.MjModel, joint_ids: NDArray[np.int_], dof_adr: NDArray[np.int_], site_id: int):
        self.joint_ids = joint_ids
        self.site_id = site_id
        # ancestor[k, i] is True when dof k lies on the path from the root to dof i
        ancestor = np.zeros((model.nv, model.nv), dtype=bool)
        for i in range(model.nv):
            k = i
            while k >= 0:
                ancestor[k, i] = True
                k = model.dof_parentid[k]
        # dofs on the path from the root to the site's body: only they move the site
        site_chain = np.zeros(model.nv, dtype=bool)
        body = model.site_bodyid[site_id]
        while body > 0:
            start, count = model.body_dofadr[body], model.body_dofnum[body]
            site_chain[start : start + count] = True
            body = model.body_parentid[body]
        n = len(dof_adr)
        #: (n,): the joint moves the site.
        self.chain = site_chain[dof_adr]
        #: Every joint moves the site (the usual serial arm): no column to zero.
        self.whole_chain = bool(self.chain.all())
        #: (k, i, 1): joint k precedes or is joint i.
        self.anc = ancestor[np.ix_(dof_adr, dof_adr)][:, :, None]
        #: (k, i, 1): both joints move the site.
        self.moves = (self.chain[:, None] & self.chain[None, :])[:, :, None]
        #: ``anc`` and ``moves`` with k ≠ i.
        self.strictly = self.anc & self.moves & ~np.eye(n, dtype=bool)[:, :, None]

    def __call__(self, data: mujoco.MjData, task: TaskSpace) -> FloatArray:
        """``∂J/∂q_k`` (n, m, n) at the configuration of ``data`` (its position stage computed).

        For a pose task the rows are ``(∂Jp/∂q_k; ∂Jr/∂q_k)``: derivatives of the Jacobian, well
        defined although the pose coordinates are not a vector space.
        """
        return self.of_frames(
            data.xaxis[self.joint_ids], data.xanchor[self.joint_ids], data.site_xpos[self.site_id], task
        )

    def _columns(self, z: Shifted, a: FloatArray, p: FloatArray) -> FloatArray:
        """The positional Jacobian columns ``z_i × (p − a_i)`` (..., n, 3), zero for joints off the site's path.

        ``z`` is the joints' axes as :func:`shifted` gives them.
        """
        col = cross_shifted(z, shifted(p[..., None, :] - a))
        return col if self.whole_chain else np.where(self.chain[:, None], col, 0.0)

    def jacobian_of_frames(self, z: FloatArray, a: FloatArray, p: FloatArray, task: TaskSpace) -> FloatArray:
        """The task Jacobian ``J`` (..., m, n) from the same frames as :meth:`of_frames`.

        Column i is ``(z_i × (p − a_i); z_i)`` for a joint on the path from the root to the site,
        zero otherwise: what ``mj_jac`` gives for hinge joints, without a second kinematics pass.
        """
        jac_p = self._columns(shifted(z), a, p).swapaxes(-1, -2)
        jac_r = (z if self.whole_chain else np.where(self.chain[:, None], z, 0.0)).swapaxes(-1, -2)
        n = z.shape[-2]
        flat = task.jacobians(jac_p.reshape(-1, 3, n), jac_r.reshape(-1, 3, n))
        return flat.reshape(*z.shape[:-2], flat.shape[-2], n)

    def of_frames(self, z: FloatArray, a: FloatArray, p: FloatArray, task: TaskSpace) -> FloatArray:
        """``∂J/∂q_k`` (..., n, m, n) from joint axes ``z``, anchors ``a`` (..., n, 3) and site position ``p`` (..., 3).

        Leading dimensions are a stack of configurations.
        """
        zs = shifted(z)
        col = self._columns(zs, a, p)  # (..., n, 3): positional columns
        cs = shifted(col)
        # element [k, i] of each array below is a 3-vector: the derivative of column i w.r.t. q_k
        z_k, z_i = _pairs(zs, rows=True), _pairs(zs, rows=False)
        before = cross_shifted(z_k, _pairs(cs, rows=False))  # z_k × col_i
        after = cross_shifted(z_i, _pairs(cs, rows=True))  # z_i × (z_k × (p − a_k)) = z_i × col_k
        dj_p = np.where(self.moves, np.where(self.anc, before, after), 0.0).swapaxes(-1, -2)  # (..., k, 3, i)
        dj_r = np.where(self.strictly, cross_shifted(z_k, z_i), 0.0).swapaxes(-1, -2)
        n = z.shape[-2]
        flat = task.jacobians(dj_p.reshape(-1, 3, n), dj_r.reshape(-1, 3, n))
        return flat.reshape(*z.shape[:-2], n, flat.shape[-2], n)


#: A 3-vector's components shifted by one and by two: ``(v_{i+1}, v_{i+2})`` (indices mod 3).
Shifted = tuple[FloatArray, FloatArray]
_NEXT, _AFTER = np.array([1, 2, 0]), np.array([2, 0, 1])


def shifted(v: FloatArray) -> Shifted:
    """``(v_{i+1}, v_{i+2})`` of (..., 3) vectors (indices mod 3): the factors of :func:`cross_shifted`."""
    return v[..., _NEXT], v[..., _AFTER]


def _pairs(v: Shifted, rows: bool) -> Shifted:
    """Both parts of per-joint ``v`` (..., n, 3) as pairs' rows ``k`` (..., n, 1, 3) or columns ``i`` (..., 1, n, 3)."""
    if rows:
        return v[0][..., :, None, :], v[1][..., :, None, :]
    return v[0][..., None, :, :], v[1][..., None, :, :]


def cross_shifted(a: Shifted, b: Shifted) -> FloatArray:
    """``a × b`` from :func:`shifted` factors, broadcast together: ``(a × b)_i = a_{i+1} b_{i+2} − a_{i+2} b_{i+1}``.

    ``np.cross``'s arithmetic, without its ~15 µs per call of moving and normalising axes (more
    than the products themselves for the small arrays of a control step); factors shifted once
    serve several products.
    """
    c = a[0] * b[1]
    c -= a[1] * b[0]
    return c


__all__ = ["JacobianDerivatives", "cross_shifted", "shifted"]
