"""Distance from the joint limits, the paper's secondary cost (4)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from redqp.costs.base import Cost, FloatArray
from redqp.errors import InputError
from redqp.robots.model import RobotModel


class JointLimitDistance(Cost):
    r"""Normalised squared distance of the joints from the middle of their ranges.

    .. math::

        H(q) = \frac{1}{2n} \sum_{i=1}^{n} \left(\frac{q_i - \bar q_i}{q_{i,\max} - q_{i,\min}}\right)^2,
        \qquad \bar q_i = \frac{q_{i,\max} + q_{i,\min}}{2},

        \frac{\partial H}{\partial q_i} = \frac{q_i - \bar q_i}{n\,(q_{i,\max} - q_{i,\min})^2}.

    ``H`` is dimensionless, zero with every joint at mid-range and ``1/8`` with every joint at a
    limit; it is minimised (``α < 0``) to keep the joints away from their limits. The gradient has
    unit rad⁻¹. A joint without a range (limits ``(−inf, +inf)``: a continuous joint) has no limit
    to keep away from: it contributes no term, its gradient entry is 0, and ``n`` counts only the
    joints with a range (so that ``H`` still reaches ``1/8`` with all of those at a limit). The
    limits are checked against a robot the first time it is evaluated and then reused, so later
    in-place changes to ``robot.lower`` / ``robot.upper`` are not seen.

    Args:
        lower: Lower joint limits ``q_min`` [rad], shape (n,). Give both limits or neither; when
            neither is given, the robot's MJCF ranges (``robot.lower``, ``robot.upper``) are used.
            ``(−inf, +inf)`` marks a joint without a range; at least one joint needs a finite one.
        upper: Upper joint limits ``q_max`` [rad], shape (n,).

    Raises:
        InputError: Only one of the limits is given, or they are not 1-D arrays of the same length
            with, per joint, either both limits finite and ``lower < upper`` or ``(−inf, +inf)``.
    """

    name = "joint_limits"
    unit = "1"
    identity_fields = ("_limits",)

    def __init__(self, lower: ArrayLike | None = None, upper: ArrayLike | None = None) -> None:
        if (lower is None) != (upper is None):
            raise InputError("joint_limits: give both 'lower' and 'upper', or neither to use the robot's joint ranges")
        self._limits: tuple[FloatArray, FloatArray] | None = None
        if lower is not None and upper is not None:
            self._limits = _validated_limits(np.asarray(lower, dtype=float), np.asarray(upper, dtype=float), "given")
        # (robot, q̄, 1/(q_max − q_min), its square over n, n) for the last robot evaluated (0 and n =
        # the number of ranged joints where a joint has no range): limits
        # are checked once per robot
        self._scaling: tuple[RobotModel, FloatArray, FloatArray, FloatArray, int] | None = None

    def limits(self, robot: RobotModel) -> tuple[FloatArray, FloatArray]:
        """The limits ``(q_min, q_max)`` [rad], each (n,), used for ``robot`` (``∓inf``: no range).

        Raises:
            InputError: The explicit limits do not have one entry per joint of ``robot``, or (robot
                limits) no joint of ``robot`` has a finite range.
        """
        if self._limits is None:
            return _validated_limits(robot.lower, robot.upper, f"robot {robot.name!r}", robot.joint_names)
        lower, upper = self._limits
        if lower.shape != (robot.n,):
            raise InputError(
                f"joint_limits: {lower.shape[0]} limits were given but robot {robot.name!r} has {robot.n} joints"
            )
        return lower, upper

    def _scales(self, robot: RobotModel) -> tuple[RobotModel, FloatArray, FloatArray, FloatArray, int]:
        scaling = self._scaling
        if scaling is None or scaling[0] is not robot:
            lower, upper = self.limits(robot)
            ranged = np.isfinite(lower)  # _validated_limits: both finite, or (−inf, +inf)
            with np.errstate(invalid="ignore"):  # −inf + inf where a joint has no range
                centre = np.where(ranged, 0.5 * (lower + upper), 0.0)
            inv_span = np.where(ranged, 1.0 / np.where(ranged, upper - lower, 1.0), 0.0)
            count = int(np.count_nonzero(ranged))
            scaling = self._scaling = (robot, centre, inv_span, inv_span * inv_span / count, count)
        return scaling

    def value(self, robot: RobotModel, q: FloatArray) -> float:
        _, centre, inv_span, _, count = self._scales(robot)
        r = (robot.check_q(q) - centre) * inv_span
        return float(r @ r) / (2 * count)

    def gradient(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        _, centre, _, weight, _ = self._scales(robot)
        return (robot.check_q(q) - centre) * weight

    def values(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        _, centre, inv_span, _, count = self._scales(robot)
        r = (q - centre) * inv_span
        return np.einsum("ij,ij->i", r, r) / (2 * count)

    def gradients(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        _, centre, _, weight, _ = self._scales(robot)
        return (q - centre) * weight

    def __repr__(self) -> str:
        if self._limits is None:
            return "JointLimitDistance()"
        lower, upper = self._limits
        return f"JointLimitDistance(lower={lower.tolist()}, upper={upper.tolist()})"


def _validated_limits(
    lower: FloatArray, upper: FloatArray, source: str, joint_names: tuple[str, ...] | None = None
) -> tuple[FloatArray, FloatArray]:
    """Check ``lower`` and ``upper`` (n,): per joint both finite with ``lower < upper``, or ``(−inf, +inf)``."""
    if lower.ndim != 1 or lower.shape != upper.shape:
        raise InputError(
            f"joint_limits: {source} limits must be 1-D arrays of equal length, "
            f"got lower {lower.shape} and upper {upper.shape}"
        )
    unranged = (lower == -np.inf) & (upper == np.inf)
    bad = ~(np.isfinite(lower) & np.isfinite(upper)) & ~unranged
    if np.any(bad):
        which = [joint_names[i] for i in np.flatnonzero(bad)] if joint_names else np.flatnonzero(bad).tolist()
        raise InputError(
            f"joint_limits: {source} limits must be finite, or (-inf, inf) for a joint without a range; "
            f"violated at joints {which}"
        )
    if np.all(unranged):
        which = list(joint_names) if joint_names else np.flatnonzero(unranged).tolist()
        raise InputError(
            f"joint_limits: {source} has no joint with a finite range (joints without one: {which}); "
            "the cost needs at least one"
        )
    ranged = ~unranged
    if np.any(lower[ranged] >= upper[ranged]):
        which = np.flatnonzero(ranged & (lower >= upper)).tolist()
        raise InputError(f"joint_limits: {source} limits need lower < upper; violated at joint indices {which}")
    return lower.copy(), upper.copy()
