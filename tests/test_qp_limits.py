"""Joint limits as velocity bounds: each limit's formula, the LimitSet intersection rule, continuous joints."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from qp_helpers import FixedBox, Rows
from redqp.errors import InputError
from redqp.resolvers.qp import (
    FORMULATIONS,
    AccelerationLimit,
    LimitSet,
    PositionLimit,
    QPResolver,
    VelocityDamper,
    VelocityLimit,
)
from redqp.resolvers.qp.assembly import bind
from redqp.robots.arm7 import arm7
from redqp.robots.model import RobotModel
from redqp.robots.paper_arm import paper_arm
from redqp.robots.taskspace import PlanarPosition
from redqp.trajectories.base import TrajectorySample

BACKEND = "daqp" if "daqp" in qpsolvers.available_solvers else qpsolvers.available_solvers[0]


def test_position_limit_keeps_the_euler_step_inside():
    """(γ/T)(q_min − q) ≤ v ≤ (γ/T)(q_max − q): q + v·dt stays in range, and returns from outside."""
    rob = arm7()
    rng = np.random.default_rng(16)
    dt = 1e-3
    limit = PositionLimit(gain=0.9)
    for _ in range(200):
        q = rng.uniform(rob.lower, rob.upper)
        b = limit.evaluate(rob, q, np.zeros(7), dt)
        np.testing.assert_allclose(b.lb, 0.9 / dt * (rob.lower - q))
        np.testing.assert_allclose(b.ub, 0.9 / dt * (rob.upper - q))
        v = rng.uniform(b.lb, b.ub)
        assert rob.within_limits(q + v * dt)
    q_out = rob.upper + 0.1
    b = PositionLimit(gain=1.0, horizon=0.01).evaluate(rob, q_out, np.zeros(7), dt)
    assert np.all(b.ub < 0)
    assert np.all(b.lb <= b.ub)
    np.testing.assert_allclose(q_out + b.ub * 0.01, rob.upper)


def test_velocity_damper_formula():
    """Inside the influence distance the approach speed is ξ(d − d_s)/(d_i − d_s); unbounded far away."""
    rob = paper_arm()
    damper = VelocityDamper(influence=0.2, safety=0.05, gain=0.8)
    q = np.array([rob.lower[0] + 0.1, 0.0, rob.upper[2] - 0.02])
    b = damper.evaluate(rob, q, np.zeros(3), 1e-3)
    np.testing.assert_allclose(b.lb[0], -0.8 * (0.1 - 0.05) / 0.15)
    np.testing.assert_allclose(b.ub[2], 0.8 * (0.02 - 0.05) / 0.15)  # inside d_s: pushed back
    assert b.ub[2] < 0
    assert np.isinf(b.ub[0])
    assert np.isinf(b.lb[1])
    assert np.isinf(b.ub[1])
    assert np.isinf(b.lb[2])


def test_velocity_and_acceleration_limits():
    """|v| ≤ v_max; q̇ − a_max T ≤ v ≤ q̇ + a_max T relative to the measured q̇."""
    rob = paper_arm()
    qd = np.array([0.3, -0.2, 1.0])
    b = VelocityLimit([1.0, 2.0, 3.0]).evaluate(rob, np.zeros(3), qd, 1e-3)
    np.testing.assert_array_equal(b.ub, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(b.lb, [-1.0, -2.0, -3.0])
    b = AccelerationLimit(50.0).evaluate(rob, np.zeros(3), qd, 2e-3)
    np.testing.assert_allclose(b.lb, qd - 0.1)
    np.testing.assert_allclose(b.ub, qd + 0.1)
    b = AccelerationLimit([10.0, 20.0, 30.0], period=0.01).evaluate(rob, np.zeros(3), qd, 1e-3)
    np.testing.assert_allclose(b.ub - qd, [0.1, 0.2, 0.3])
    with pytest.raises(InputError, match="VelocityLimit vmax has 2 entries but the robot has 3 joints"):
        VelocityLimit([1.0, 2.0]).evaluate(rob, np.zeros(3), qd, 1e-3)


def test_limit_set_intersects_and_resolves_conflicts_by_order():
    """Boxes intersect elementwise; on conflict the earlier limit wins; lb ≤ ub always."""
    rob = paper_arm()
    rng = np.random.default_rng(17)
    dt = 1e-3
    for _ in range(300):
        q = rng.uniform(rob.lower - 0.3, rob.upper + 0.3)  # also outside the ranges
        qd = rng.normal(scale=2.0, size=3)
        limits = [PositionLimit(), VelocityDamper(), VelocityLimit(2.0), AccelerationLimit(100.0)]
        for order in (limits, limits[::-1]):
            b = LimitSet(order).evaluate(rob, q, qd, dt)
            assert np.all(b.lb <= b.ub)
    # outside the upper limit of joint 0 while moving up: position and acceleration conflict
    q = rob.upper + np.array([0.05, -1.0, -1.0])
    qd = np.array([1.0, 0.0, 0.0])
    pos, acc = PositionLimit(gain=1.0, horizon=0.1), AccelerationLimit(1.0)
    first_pos = LimitSet([pos, acc]).evaluate(rob, q, qd, dt)
    first_acc = LimitSet([acc, pos]).evaluate(rob, q, qd, dt)
    assert first_pos.lb[0] == first_pos.ub[0] == pytest.approx(-0.5)  # position bound kept exactly
    assert first_acc.lb[0] == first_acc.ub[0] == pytest.approx(1.0 - 1e-3)  # acceleration bound kept
    # a limit whose own interval is empty contributes its midpoint
    b = LimitSet([FixedBox([1.0, 0.0, 0.0], [0.0, 1.0, 1.0])]).evaluate(rob, q, qd, dt)
    np.testing.assert_array_equal(b.lb, [0.5, 0.0, 0.0])
    np.testing.assert_array_equal(b.ub, [0.5, 1.0, 1.0])


def test_limit_constructor_validation_messages():
    """Non-positive or non-finite parameters raise InputError with a clear message."""
    cases = [
        (lambda: PositionLimit(gain=0.0), "PositionLimit gain must be finite and > 0, got 0.0"),
        (lambda: PositionLimit(gain=1.5), "PositionLimit gain must be in (0, 1], got 1.5"),
        (lambda: PositionLimit(horizon=-1.0), "PositionLimit horizon must be finite and > 0, got -1.0"),
        (lambda: VelocityDamper(influence=0.1, safety=0.2), "VelocityDamper safety distance (0.2) must be smaller"),
        (lambda: VelocityDamper(gain=np.nan), "VelocityDamper gain must be finite and > 0, got nan"),
        (lambda: VelocityLimit([1.0, -1.0]), "VelocityLimit vmax must be finite and > 0, got [1.0, -1.0]"),
        (lambda: AccelerationLimit(np.inf), "AccelerationLimit amax must be finite and > 0, got inf"),
        (lambda: LimitSet([object()]), "LimitSet entries must be Limit instances, got object"),
    ]
    for build, message in cases:
        with pytest.raises(InputError) as info:
            build()
        assert str(info.value).startswith(message), str(info.value)


def _intersection_by_joint(limits, robot, q, qd, dt):
    """The LimitSet rule of its docstring, joint by joint: the earlier limits win, a conflict pins."""
    lb = ub = None
    for limit in limits:
        part = limit.evaluate(robot, q, qd, dt)
        lo, hi = part.lb.copy(), part.ub.copy()
        for i in range(robot.n):
            if lo[i] > hi[i]:  # a limit's own empty interval: its midpoint
                lo[i] = hi[i] = 0.5 * (lo[i] + hi[i])
        if lb is None:
            lb, ub = lo, hi
            continue
        for i in range(robot.n):
            if max(lb[i], lo[i]) <= min(ub[i], hi[i]):
                lb[i], ub[i] = max(lb[i], lo[i]), min(ub[i], hi[i])
            else:  # the point of the interval so far nearest to the new limit's
                lb[i] = ub[i] = lb[i] if hi[i] < lb[i] else ub[i]
    return lb, ub


def test_limit_set_evaluate_into_intersects_by_the_documented_rule():
    """In-place intersection: the documented rule, conflicts and empty intervals included; rows kept aside."""
    robot = paper_arm()
    rng = np.random.default_rng(43)
    sets = [
        [PositionLimit()],
        [PositionLimit(), VelocityDamper(), VelocityLimit(2.0), AccelerationLimit(100.0)],
        [AccelerationLimit(1.0), PositionLimit(gain=1.0, horizon=0.1), VelocityDamper(influence=0.2, safety=0.1)],
    ]
    conflicts = 0
    for limits in sets:
        for order in (limits, limits[::-1]):
            ls = LimitSet(order)
            for _ in range(100):
                q = rng.uniform(robot.lower - 0.3, robot.upper + 0.3)
                qd = rng.normal(scale=2.0, size=3)
                expected_lb, expected_ub = _intersection_by_joint(order, robot, q, qd, 1e-3)
                lb, ub = np.empty(3), np.empty(3)
                assert ls.evaluate_into(robot, q, qd, 1e-3, lb, ub)
                np.testing.assert_array_equal(lb, expected_lb)
                np.testing.assert_array_equal(ub, expected_ub)
                conflicts += int(np.any(lb == ub))
    assert conflicts > 10  # the conflict rule was exercised
    lb, ub = np.empty(3), np.empty(3)
    assert not LimitSet([Rows(3)]).evaluate_into(robot, np.zeros(3), np.zeros(3), 1e-3, lb, ub)
    with_rows = LimitSet([VelocityLimit(2.0), Rows(3), Rows(3, h=0.5)])
    assert not with_rows.evaluate_into(robot, np.zeros(3), np.zeros(3), 1e-3, lb, ub)
    np.testing.assert_array_equal(lb, -np.ones(3))  # the box is written all the same
    assert [float(h[0]) for _, h in with_rows.rows] == [0.3, 0.5]
    b = with_rows.evaluate(robot, np.zeros(3), np.zeros(3), 1e-3)
    np.testing.assert_array_equal(b.G, np.ones((2, 3)))
    np.testing.assert_array_equal(b.h, [0.3, 0.5])


# -- continuous joints ------------------------------------------------------------------------------

CONTINUOUS_XML = """
<mujoco>
  <worldbody>
    <body name="a"><joint name="j1" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0 .3 0 0" size=".02" mass="1"/>
      <body name="b" pos=".3 0 0"><joint name="j2" type="hinge" axis="0 0 1" range="-90 90" limited="true"/>
        <geom type="capsule" fromto="0 0 0 .25 0 0" size=".02" mass=".7"/>
        <body name="c" pos=".25 0 0"><joint name="j3" type="hinge" axis="0 0 1"/>
          <geom type="capsule" fromto="0 0 0 .2 0 0" size=".02" mass=".4"/><site name="ee" pos=".2 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_stacked_limits_equal_each_row_evaluated_alone():
    """evaluate_stack of (B, n) states, each row with its own ranges (some unbounded): evaluate_into per row."""
    robot = paper_arm()
    rng = np.random.default_rng(7)
    nsim = 64
    lower = robot.lower + rng.uniform(0.0, 0.5, size=(nsim, 3))
    upper = robot.upper - rng.uniform(0.0, 0.5, size=(nsim, 3))
    lower[::5, 0], upper[::5, 0] = -np.inf, np.inf  # a continuous joint in some rows
    q = rng.uniform(lower.clip(-4.0) - 0.3, upper.clip(None, 7.0) + 0.3)
    qd = rng.normal(scale=2.0, size=(nsim, 3))
    limits = [AccelerationLimit(1.0), PositionLimit(gain=1.0, horizon=0.1), VelocityDamper(), VelocityLimit(2.0)]
    pinned = 0
    for order in (limits, limits[::-1]):
        ls = LimitSet(order)
        assert ls.stackable
        lb, ub = np.empty((nsim, 3)), np.empty((nsim, 3))
        ls.evaluate_stack(lower, upper, q, qd, 1e-3, lb, ub)
        for i in range(nsim):
            row = RobotModel.__new__(RobotModel)  # only the ranges and n are read by the limits
            row.lower, row.upper, row.n = lower[i], upper[i], 3
            one_lb, one_ub = np.empty(3), np.empty(3)
            ls.evaluate_into(row, q[i], qd[i], 1e-3, one_lb, one_ub)
            np.testing.assert_array_equal(lb[i], one_lb)
            np.testing.assert_array_equal(ub[i], one_ub)
        pinned += int(np.sum(lb == ub))
    assert pinned > 10  # conflicts were part of it
    with pytest.raises(InputError, match=r"FixedBox.* cannot evaluate stacked states \(only the built-in limits can\)"):
        LimitSet([FixedBox(-np.ones(3), np.ones(3))]).evaluate_stack(lower, upper, q, qd, 1e-3, lb, ub)
    with pytest.raises(InputError, match=r"stacked limits need \(B, n\) arrays of one shape"):
        LimitSet(limits).evaluate_stack(lower, upper, q[:, :2], qd, 1e-3, lb, ub)


def test_continuous_joints_get_no_position_constraint():
    """Joints without a range (lower = −inf, upper = +inf): unbounded velocity, no row, no box when all are."""
    robot = RobotModel.from_xml(CONTINUOUS_XML, "ee", PlanarPosition())
    assert np.isinf(robot.lower[[0, 2]]).all()
    assert np.isinf(robot.upper[[0, 2]]).all()
    q = np.array([3.0, 0.5, -7.0])  # far beyond any ±π
    for limits in (LimitSet([PositionLimit()]), LimitSet([PositionLimit(), VelocityDamper()])):
        b = limits.evaluate(robot, q, np.zeros(3), 1e-3)
        assert b.G is None
        np.testing.assert_array_equal(b.lb[[0, 2]], -np.inf)
        np.testing.assert_array_equal(b.ub[[0, 2]], np.inf)
        assert np.isfinite(b.lb[1])
        assert np.isfinite(b.ub[1])
    seen = []

    def recording(problem, initvals):
        seen.append(problem)
        return qpsolvers.solve_problem(problem, BACKEND).x

    res = QPResolver(robot, "qp", limits=PositionLimit(), solver=recording)
    state = robot.kinematics(q)
    assert res.resolve(state, TrajectorySample(0.0, state.x.copy(), np.array([0.05, 0.02])), np.zeros(3)).status == "ok"
    assert seen[-1].G is None
    np.testing.assert_array_equal(seen[-1].lb[[0, 2]], -np.inf)
    # with every joint continuous, the position limit leaves no constraint at all but the task
    free = RobotModel.from_xml(CONTINUOUS_XML.replace(' range="-90 90" limited="true"', ""), "ee", PlanarPosition())
    assembler = bind(FORMULATIONS["qp"], 3, 2, res.weights)
    bounds = LimitSet([PositionLimit()]).evaluate(free, q, np.zeros(3), 1e-3)
    assembler.start(free.kinematics(q).jacobian, np.zeros(2), np.zeros(3), bounds)
    ws = assembler.prepare(0, None)
    assert ws is not None
    assert not ws.box
    assert ws.n_in == 0
    assert ws.C.shape == (2, 3)  # the two task rows only
