"""The 3-dof direct-drive planar arm of Soto & Campa, in MJCF and in closed form.

The arm moves in the vertical xy plane (y up, gravity along −y), joint 1 at the world origin,
angles measured from +x counter-clockwise, so ``q = [270°, 0, 0]`` hangs it straight down.
The closed-form model (:class:`AnalyticPaperArm`) implements eqs. (14)–(16) and the dynamics of
``docs/reconstruction.md``; the MJCF (:func:`paper_arm_xml`) is built from the same parameters, so
the two agree to round-off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from redqp.errors import InputError
from redqp.robots.model import FloatArray, RobotModel
from redqp.robots.planar import LinkParameters, planar_chain_xml
from redqp.robots.taskspace import PlanarPosition, TaskSpace

Triple = tuple[float, float, float]

# Tolerance on |cos q2| > 1 in the inverse kinematics, absorbing round-off at full stretch.
_REACH_TOLERANCE = 1e-12


@dataclass(frozen=True)
class PaperArmParameters:
    """Dynamic parameters of the paper's arm. RECONSTRUCTED: Table 1 of the paper is lost.

    The defaults are the reconstruction of ``docs/reconstruction.md``, not the paper's values:
    equal links of 0.3134 m reproduce the paper's start point ``f([270°, 175°, 0°]) =
    (0.0546, 0.3110)`` m; masses, centres of mass and inertias are estimates for aluminium links
    carrying the next motor; torque limits are the rated peaks of the DM1200A, DM1030B and
    DM1004C motors.

    Each field but ``g0`` holds one value per link or joint, in the order 1, 2, 3; the closed-form
    model names them as the paper does (``l1``, ``m2``, ``lc3``, ``I1``, ...).

    Attributes:
        lengths: Link lengths ``l1, l2, l3`` [m].
        masses: Link masses ``m1, m2, m3`` [kg].
        coms: Distances ``lc1, lc2, lc3`` from each joint to the centre of mass of its link [m].
        inertias: Moments of inertia ``I1, I2, I3`` of the links about their centres of mass (z
            axis) [kg m²].
        g0: Gravitational acceleration, along −y [m/s²].
        torque_limits: Motor torque bounds ``|τᵢ| ≤ τᵢ,max`` [N m].
        q_lower: Lower joint limits [rad]: 180°, −150°, −150°.
        q_upper: Upper joint limits [rad]: 360°, 150°, 150°.
        ranges: Whether the joints carry ``q_lower … q_upper`` as their ranges. These are the
            operating ranges of the joint-limit cost (4), not hard stops of the direct-drive arm;
            the paper gives no ranges for its potential-energy and manipulability experiments,
            which run with ``False``: joints without a range (no violation, no joint-limit term,
            no QP bound). Either way ``q_lower`` and ``q_upper`` centre the closed-form inverse
            kinematics' angle windows (:meth:`AnalyticPaperArm.inverse_kinematics`).
    """

    lengths: Triple = (0.3134, 0.3134, 0.3134)
    masses: Triple = (6.5, 2.6, 0.5)
    coms: Triple = (0.25, 0.24, 0.12)
    inertias: Triple = (0.060, 0.025, 0.004)
    g0: float = 9.81
    torque_limits: Triple = (200.0, 30.0, 4.0)
    q_lower: Triple = (math.radians(180.0), math.radians(-150.0), math.radians(-150.0))
    q_upper: Triple = (math.radians(360.0), math.radians(150.0), math.radians(150.0))
    ranges: bool = True

    def links(self) -> tuple[LinkParameters, ...]:
        """The three links as :class:`~redqp.robots.planar.LinkParameters` (validates them)."""
        for lo, hi in zip(self.q_lower, self.q_upper, strict=True):  # the IK windows, with or without ranges
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise InputError(f"joint window [{lo}, {hi}] rad must be finite with lower < upper")
        none = (None, None, None)
        lower, upper = (self.q_lower, self.q_upper) if self.ranges else (none, none)
        columns = (self.lengths, self.masses, self.coms, self.inertias, self.torque_limits, lower, upper)
        return tuple(LinkParameters(*link) for link in zip(*columns, strict=True))


def paper_arm_xml(params: PaperArmParameters | None = None) -> str:
    """MJCF of the paper's arm: gravity ``(0, −g0, 0)``, timestep 1 ms, torque motors.

    Hinge joints ``q1, q2, q3`` about +z carry the joint limits as ``range`` with
    ``limited="false"`` (not enforced), or no range when ``params.ranges`` is false; no damping,
    armature or friction; explicit inertials;
    site ``ee`` at the tip of link 3; contacts disabled. See :func:`~redqp.robots.planar.planar_chain_xml`.

    Args:
        params: Parameters; default the reconstructed :class:`PaperArmParameters`.
    """
    p = params or PaperArmParameters()
    return planar_chain_xml(p.links(), gravity=(0.0, -p.g0, 0.0), model_name="paper_arm")


def paper_arm(params: PaperArmParameters | None = None, task: TaskSpace | None = None) -> RobotModel:
    """The paper's arm as a :class:`RobotModel` named ``paper_arm`` (site ``ee``).

    Args:
        params: Parameters; default the reconstructed :class:`PaperArmParameters`.
        task: Task space; default the xy position of the end-effector, ``PlanarPosition("xy")``.
    """
    return RobotModel.from_xml(paper_arm_xml(params), site="ee", task=task or PlanarPosition("xy"), name="paper_arm")


def _wrap(angle: float, centre: float) -> float:
    """``angle`` [rad] shifted by a multiple of 2π into ``[centre − π, centre + π)``."""
    return centre + (angle - centre + math.pi) % (2.0 * math.pi) - math.pi


class AnalyticPaperArm:
    """Closed-form kinematics and dynamics of the paper's 3-dof planar arm.

    Notation: ``sᵢ = sin qᵢ``, ``s12 = sin(q1 + q2)``, ``s23 = sin(q2 + q3)``, ``s123 =
    sin(q1 + q2 + q3)``, likewise for cosines. Joint vectors are (3,) [rad], velocities [rad/s].
    The potential energy is zero at joint 1 (the world origin) with y up, the same convention as
    :meth:`RobotModel.potential_energy` and MuJoCo's ``mj_energyPos`` for :func:`paper_arm`.

    Args:
        params: Parameters; default the reconstructed :class:`PaperArmParameters`.
    """

    n = 3

    def __init__(self, params: PaperArmParameters | None = None) -> None:
        self.params = p = params or PaperArmParameters()
        p.links()  # validates the parameters
        self.centres = (np.asarray(p.q_lower) + np.asarray(p.q_upper)) / 2.0
        (l1, l2, _), (m1, m2, m3), (lc1, lc2, lc3) = p.lengths, p.masses, p.coms
        self._beta = np.array([m1 * lc1 + (m2 + m3) * l1, m2 * lc2 + m3 * l2, m3 * lc3])

    @staticmethod
    def _check(v: FloatArray, what: str) -> FloatArray:
        arr = np.asarray(v, dtype=float)
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise InputError(f"{what} must be a finite vector of shape (3,), got {arr!r}")
        return arr

    def _absolute_angles(self, q: FloatArray) -> FloatArray:
        """``(q1, q1 + q2, q1 + q2 + q3)``: the link angles from +x [rad]."""
        return np.cumsum(self._check(q, "q"))

    def _link_vectors(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The x and y components of ``lᵢ (cos, sin)`` of each link's absolute angle, each (3,) [m]."""
        p = self.params
        angles = self._absolute_angles(q)
        lengths = np.array(p.lengths)
        return lengths * np.cos(angles), lengths * np.sin(angles)

    # -- kinematics -------------------------------------------------------------------------------
    def pose(self, q: FloatArray) -> FloatArray:
        r"""End-effector pose, eq. (14), shape (3,): ``(x, y) [m]`` and ``φ [rad]``.

        .. math::
            x = l_1 c_1 + l_2 c_{12} + l_3 c_{123},\quad
            y = l_1 s_1 + l_2 s_{12} + l_3 s_{123},\quad
            φ = q_1 + q_2 + q_3
        """
        lx, ly = self._link_vectors(q)
        return np.array([lx.sum(), ly.sum(), float(np.sum(q))])

    def position(self, q: FloatArray) -> FloatArray:
        """End-effector position ``f(q) = (x, y)`` [m], shape (2,)."""
        return self.pose(q)[:2]

    def jacobian(self, q: FloatArray) -> FloatArray:
        """Position Jacobian ``J = ∂(x, y)/∂q``, eq. (16), shape (2, 3) [m/rad].

        Column ``k`` is the 90° rotation of the vector from joint ``k`` to the end-effector:
        ``J = [[−l1 s1 − l2 s12 − l3 s123, −l2 s12 − l3 s123, −l3 s123],
        [l1 c1 + l2 c12 + l3 c123, l2 c12 + l3 c123, l3 c123]]``.
        """
        lx, ly = self._link_vectors(q)
        to_tip_x = np.cumsum(lx[::-1])[::-1]  # Σ_{i≥k} lᵢ c_{1..i}
        to_tip_y = np.cumsum(ly[::-1])[::-1]
        return np.vstack([-to_tip_y, to_tip_x])

    def inverse_kinematics(self, x: float, y: float, phi: float, elbow: int = 1) -> FloatArray:
        r"""Joint angles reaching the pose ``(x, y, φ)``, eq. (15), shape (3,) [rad].

        .. math::
            p_{wx} = x − l_3 \cos φ,\quad p_{wy} = y − l_3 \sin φ,\quad
            c_2 = \frac{p_{wx}^2 + p_{wy}^2 − l_1^2 − l_2^2}{2 l_1 l_2},\quad
            s_2 = \pm\sqrt{1 − c_2^2},

            q_2 = \operatorname{atan2}(s_2, c_2),\quad
            q_1 = \operatorname{atan2}((l_1 + l_2 c_2) p_{wy} − l_2 s_2 p_{wx},\,
            (l_1 + l_2 c_2) p_{wx} + l_2 s_2 p_{wy}),\quad q_3 = φ − q_1 − q_2

        Each angle is then shifted by a multiple of 2π into the window ``[q̄ᵢ − π, q̄ᵢ + π)``
        centred on the midpoint ``q̄ᵢ`` of its joint range (so q1 ∈ [90°, 450°) for the default
        limits); the pose is unchanged, φ only modulo 2π.

        Args:
            x: End-effector x [m].
            y: End-effector y [m].
            phi: End-effector orientation φ [rad].
            elbow: Sign of ``s2``: +1 or −1.

        Raises:
            InputError: When ``elbow`` is not ±1 or the wrist point is out of reach.
        """
        if elbow not in (1, -1):
            raise InputError(f"elbow must be +1 or -1, got {elbow!r}")
        if not all(math.isfinite(v) for v in (x, y, phi)):
            raise InputError(f"pose (x={x} m, y={y} m, φ={phi} rad) must be finite")
        l1, l2, l3 = self.params.lengths
        pwx, pwy = x - l3 * math.cos(phi), y - l3 * math.sin(phi)
        c2 = (pwx**2 + pwy**2 - l1**2 - l2**2) / (2.0 * l1 * l2)
        if abs(c2) > 1.0 + _REACH_TOLERANCE:
            raise InputError(
                f"pose (x={x} m, y={y} m, φ={math.degrees(phi):.6g}°) is out of reach: "
                f"the wrist point ({pwx:.4g}, {pwy:.4g}) m is {math.hypot(pwx, pwy):.4g} m from joint 1, "
                f"outside [{abs(l1 - l2):.4g}, {l1 + l2:.4g}] m"
            )
        c2 = min(1.0, max(-1.0, c2))
        s2 = elbow * math.sqrt(1.0 - c2**2)
        q2 = math.atan2(s2, c2)
        q1 = math.atan2((l1 + l2 * c2) * pwy - l2 * s2 * pwx, (l1 + l2 * c2) * pwx + l2 * s2 * pwy)
        q3 = phi - q1 - q2
        return np.array([_wrap(angle, centre) for angle, centre in zip((q1, q2, q3), self.centres, strict=True)])

    # -- dynamics ---------------------------------------------------------------------------------
    def mass_matrix(self, q: FloatArray) -> FloatArray:
        r"""Joint-space inertia ``M(q)`` [kg m²], shape (3, 3), symmetric positive definite.

        .. math::
            M_{11} = I_1 + I_2 + I_3 + m_1 l_{c1}^2 + m_2(l_1^2 + l_{c2}^2 + 2 l_1 l_{c2} c_2)
                + m_3(l_1^2 + l_2^2 + l_{c3}^2 + 2 l_1 l_2 c_2 + 2 l_1 l_{c3} c_{23} + 2 l_2 l_{c3} c_3)

            M_{12} = I_2 + I_3 + m_2(l_{c2}^2 + l_1 l_{c2} c_2)
                + m_3(l_2^2 + l_{c3}^2 + l_1 l_2 c_2 + l_1 l_{c3} c_{23} + 2 l_2 l_{c3} c_3)

            M_{13} = I_3 + m_3(l_{c3}^2 + l_1 l_{c3} c_{23} + l_2 l_{c3} c_3),\quad
            M_{22} = I_2 + I_3 + m_2 l_{c2}^2 + m_3(l_2^2 + l_{c3}^2 + 2 l_2 l_{c3} c_3)

            M_{23} = I_3 + m_3(l_{c3}^2 + l_2 l_{c3} c_3),\quad M_{33} = I_3 + m_3 l_{c3}^2
        """
        p = self.params
        (l1, l2, _), (m1, m2, m3), (lc1, lc2, lc3), (i1, i2, i3) = p.lengths, p.masses, p.coms, p.inertias
        _, q2, q3 = self._check(q, "q")
        c2, c3, c23 = math.cos(q2), math.cos(q3), math.cos(q2 + q3)
        m33 = i3 + m3 * lc3**2
        m23 = m33 + m3 * l2 * lc3 * c3
        m22 = i2 + m2 * lc2**2 + m3 * l2**2 + m33 + 2.0 * m3 * l2 * lc3 * c3
        m13 = m23 + m3 * l1 * lc3 * c23
        m12 = m22 + (m2 * lc2 + m3 * l2) * l1 * c2 + m3 * l1 * lc3 * c23
        m11 = (
            i1
            + m1 * lc1**2
            + (m2 + m3) * l1**2
            + m22
            + 2.0 * (m2 * lc2 + m3 * l2) * l1 * c2
            + 2.0 * m3 * l1 * lc3 * c23
        )
        return np.array([[m11, m12, m13], [m12, m22, m23], [m13, m23, m33]])

    def coriolis_matrix(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        r"""Coriolis and centrifugal matrix ``C(q, q̇)`` [kg m²/s], shape (3, 3).

        With ``h2 = l1(m2 lc2 + m3 l2) s2 + m3 l1 lc3 s23``, ``h3 = m3 lc3(l1 s23 + l2 s3)`` and
        ``h4 = m3 l2 lc3 s3``:

        .. math::
            C = \begin{bmatrix}
                −h_2 \dot q_2 − h_3 \dot q_3 & −h_2(\dot q_1 + \dot q_2) − h_3 \dot q_3
                    & −h_3(\dot q_1 + \dot q_2 + \dot q_3) \\
                h_2 \dot q_1 − h_4 \dot q_3 & −h_4 \dot q_3 & −h_4(\dot q_1 + \dot q_2 + \dot q_3) \\
                h_3 \dot q_1 + h_4 \dot q_2 & h_4(\dot q_1 + \dot q_2) & 0
            \end{bmatrix}

        It satisfies ``Ṁ = C + Cᵀ`` (``Ṁ − 2C`` skew-symmetric).
        """
        p = self.params
        (l1, l2, _), (_, m2, m3), (_, lc2, lc3) = p.lengths, p.masses, p.coms
        _, q2, q3 = self._check(q, "q")
        w1, w2, w3 = self._check(qd, "qd")
        s2, s3, s23 = math.sin(q2), math.sin(q3), math.sin(q2 + q3)
        h2 = l1 * (m2 * lc2 + m3 * l2) * s2 + m3 * l1 * lc3 * s23
        h3 = m3 * lc3 * (l1 * s23 + l2 * s3)
        h4 = m3 * l2 * lc3 * s3
        return np.array(
            [
                [-h2 * w2 - h3 * w3, -h2 * (w1 + w2) - h3 * w3, -h3 * (w1 + w2 + w3)],
                [h2 * w1 - h4 * w3, -h4 * w3, -h4 * (w1 + w2 + w3)],
                [h3 * w1 + h4 * w2, h4 * (w1 + w2), 0.0],
            ]
        )

    def potential_energy(self, q: FloatArray) -> float:
        r"""Gravitational potential energy ``U(q)`` [J], zero when every centre of mass is at y = 0.

        .. math::
            U = g_0(β_1 s_1 + β_2 s_{12} + β_3 s_{123}),\quad
            β_1 = m_1 l_{c1} + (m_2 + m_3) l_1,\ β_2 = m_2 l_{c2} + m_3 l_2,\ β_3 = m_3 l_{c3}

        This is ``Σ mᵢ g0 yᵢ`` with ``yᵢ`` the height of centre of mass ``i`` above joint 1.
        """
        return float(self.params.g0 * self._beta @ np.sin(self._absolute_angles(q)))

    def gravity(self, q: FloatArray) -> FloatArray:
        r"""Gravity torques ``g(q) = ∇U(q)`` [N m], shape (3,).

        .. math::
            g = g_0 [β_1 c_1 + β_2 c_{12} + β_3 c_{123},\ β_2 c_{12} + β_3 c_{123},\ β_3 c_{123}]
        """
        terms = self.params.g0 * self._beta * np.cos(self._absolute_angles(q))
        return np.cumsum(terms[::-1])[::-1]

    def bias(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """Bias torques ``C(q, q̇) q̇ + g(q)`` [N m], shape (3,): MuJoCo's ``qfrc_bias``."""
        return self.coriolis_matrix(q, qd) @ self._check(qd, "qd") + self.gravity(q)

    # -- manipulability ---------------------------------------------------------------------------
    def _minors(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The 2×2 minors ``(A, B, C)`` of J (columns 12, 13, 23) and their ∂/∂(q2, q3), (3,), (3, 2)."""
        l1, l2, l3 = self.params.lengths
        _, q2, q3 = self._check(q, "q")
        s2, s3, s23 = math.sin(q2), math.sin(q3), math.sin(q2 + q3)
        c2, c3, c23 = math.cos(q2), math.cos(q3), math.cos(q2 + q3)
        minors = np.array([l1 * (l2 * s2 + l3 * s23), l3 * (l1 * s23 + l2 * s3), l2 * l3 * s3])
        d_minors = np.array(
            [
                [l1 * (l2 * c2 + l3 * c23), l1 * l3 * c23],
                [l1 * l3 * c23, l3 * (l1 * c23 + l2 * c3)],
                [0.0, l2 * l3 * c3],
            ]
        )
        return minors, d_minors

    def manipulability(self, q: FloatArray) -> float:
        """Manipulability ``w = sqrt(det(J Jᵀ)) = sqrt(A² + B² + C²)`` [m²] (Cauchy–Binet).

        ``A = l1(l2 s2 + l3 s23)``, ``B = l3(l1 s23 + l2 s3)``, ``C = l2 l3 s3`` are the 2×2 minors
        of J; ``w`` does not depend on q1 and vanishes at ``[q2, q3] = [mπ, nπ]``.
        """
        minors, _ = self._minors(q)
        return float(np.linalg.norm(minors))

    def manipulability_gradient(self, q: FloatArray) -> FloatArray:
        r"""Gradient ``∇w(q)`` [m²/rad], shape (3,).

        .. math::
            \frac{∂w}{∂q_1} = 0,\quad
            \frac{∂w}{∂q_2} = \frac{A l_1(l_2 c_2 + l_3 c_{23}) + B l_1 l_3 c_{23}}{w},\quad
            \frac{∂w}{∂q_3} = \frac{A l_1 l_3 c_{23} + B l_3(l_1 c_{23} + l_2 c_3) + C l_2 l_3 c_3}{w}

        At a singular configuration (``w = 0``) ``w`` is not differentiable; the zero vector is
        returned, a valid subgradient there since w attains its minimum.
        """
        minors, d_minors = self._minors(q)
        w = float(np.linalg.norm(minors))
        if w == 0.0:
            return np.zeros(3)
        return np.concatenate([[0.0], minors @ d_minors / w])
