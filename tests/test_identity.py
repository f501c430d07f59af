"""Every key that decides what runs share is an explicit identity: equal parameters, or the same object."""

from __future__ import annotations

import numpy as np
import pytest

from redqp.batched.costs import BatchCosts
from redqp.batched.engine import _Batched
from redqp.batched.qp import stackable
from redqp.compose.build import build
from redqp.costs import CustomCost, JointLimitDistance, Manipulability, PlanarManipulability3, PotentialEnergy
from redqp.experiments import paper_run
from redqp.identity import Identified, freeze
from redqp.resolvers.qp import PositionLimit, QPResolver, VelocityDamper
from redqp.resolvers.qp.inputs import QPWeights
from redqp.resolvers.qp.limit_set import LimitSet
from redqp.resolvers.qp.limits import AccelerationLimit, VelocityLimit
from redqp.robots.paper_arm import paper_arm
from redqp.trajectories import Circle, FixedPoint, Line
from redqp.trajectories.pose import ConstantOrientation, PoseTrajectory, SlerpOrientation


def _same(a: Identified, b: Identified) -> bool:
    return a.identity() == b.identity() and hash(a.identity()) == hash(b.identity())


@pytest.mark.parametrize(
    ("make", "other"),
    [
        (lambda: JointLimitDistance(), lambda: JointLimitDistance([-1, -1, -1], [1, 1, 1])),
        (lambda: JointLimitDistance([-1, -1, -1], [1, 1, 1]), lambda: JointLimitDistance([-1, -1, -1], [1, 1, 2])),
        (lambda: PlanarManipulability3([0.3, 0.3, 0.3]), lambda: PlanarManipulability3([0.3, 0.3, 0.4])),
        (lambda: PotentialEnergy(), lambda: Manipulability()),
        (lambda: PositionLimit(0.95), lambda: PositionLimit(0.9)),
        (lambda: PositionLimit(0.95), lambda: PositionLimit(0.95, horizon=0.01)),
        (lambda: VelocityDamper(0.3, 0.05, 0.5), lambda: VelocityDamper(0.3, 0.05, 0.6)),
        (lambda: VelocityLimit([1.0, 2.0, 3.0]), lambda: VelocityLimit([1.0, 2.0, 3.5])),
        (lambda: AccelerationLimit(5.0), lambda: AccelerationLimit(5.0, period=0.01)),
        (
            lambda: LimitSet([PositionLimit(), VelocityLimit(1.0)]),
            lambda: LimitSet([VelocityLimit(1.0), PositionLimit()]),
        ),
        (lambda: QPWeights(joint=[1.0, 2.0, 3.0]), lambda: QPWeights(joint=[1.0, 2.0, 4.0])),
        (lambda: QPWeights(), lambda: QPWeights(slack=1e5)),
        (lambda: Circle([0.0, 0.5], 0.1, 2.0), lambda: Circle([0.0, 0.5], 0.1, 2.5)),
        (lambda: Circle([0.0, 0.5], 0.1, 2.0), lambda: Circle([0.0, 0.5], 0.1, 2.0, start_angle=0.1)),
        (lambda: Line([0, 0], [1, 0], 1.0), lambda: Line([0, 0], [1, 0], 1.0, time_law="smooth")),
        (lambda: FixedPoint([0.1, 0.2]), lambda: FixedPoint([0.1, 0.3])),
        (
            lambda: PoseTrajectory(FixedPoint([0, 0, 1]), ConstantOrientation([1, 0, 0, 0])),
            lambda: PoseTrajectory(FixedPoint([0, 0, 1]), SlerpOrientation([1, 0, 0, 0], [0, 1, 0, 0], 1.0)),
        ),
    ],
)
def test_built_in_parts_are_equal_by_type_and_parameters(make, other) -> None:  # type: ignore[no-untyped-def]
    """Two separately built parts with equal parameters are one; a parameter changed makes them two."""
    assert _same(make(), make())
    assert not _same(make(), other())


def test_custom_costs_are_equal_only_with_the_same_functions() -> None:
    """A custom cost's repr names neither function: its identity holds them by object identity."""

    def value(q):  # type: ignore[no-untyped-def]
        return 0.0

    def gradient(q):  # type: ignore[no-untyped-def]
        return 0 * q

    assert _same(CustomCost(value, gradient), CustomCost(value, gradient))
    assert repr(CustomCost(value, gradient)) == repr(CustomCost(lambda q: 1.0, gradient))
    assert not _same(CustomCost(value, gradient), CustomCost(lambda q: 1.0, gradient))
    assert not _same(CustomCost(value, gradient), CustomCost(value, gradient, name="other"))


def test_a_subclass_without_its_own_fields_is_only_itself() -> None:
    """A subclass may carry parameters its parent does not know: it never merges with another instance."""

    class Scaled(PositionLimit):
        def __init__(self, scale: float) -> None:
            super().__init__()
            self.scale = scale

    a = Scaled(1.0)
    assert _same(a, a)
    assert not _same(Scaled(1.0), Scaled(1.0))
    assert not _same(Scaled(1.0), PositionLimit())


def test_freeze_keys_values_not_spellings() -> None:
    """Arrays by dtype, shape and bytes; numbers with their type; mappings regardless of order; the rest by object."""
    assert freeze(np.array([1.0, 2.0])) == freeze(np.array([1.0, 2.0]))
    assert freeze(np.array([1.0, 2.0])) != freeze(np.array([[1.0, 2.0]]))
    assert freeze(np.array([1, 2])) != freeze(np.array([1.0, 2.0]))
    assert freeze(1) != freeze(1.0)
    assert freeze({"a": 1, "b": [2]}) == freeze({"b": [2], "a": 1})
    thing = object()
    assert freeze(thing) == freeze(thing) != freeze(object())


def test_batch_costs_group_equal_costs_and_separate_the_others() -> None:
    """Runs of equal costs on equal ranges share one call; a different custom cost or range is its own group."""
    robot = paper_arm()
    narrow = paper_arm()
    narrow.upper = narrow.upper - 0.1
    same_a, same_b = JointLimitDistance(), JointLimitDistance()
    first = CustomCost(lambda q: 0.1, lambda q: 0 * q)
    second = CustomCost(lambda q: 0.5, lambda q: 0 * q)
    costs = BatchCosts([same_a, same_b, first, second, same_a, None], [robot, robot, robot, robot, narrow, robot])
    assert [g[2].tolist() for g in costs.groups] == [[0, 1], [2], [3], [4]]
    values = costs.values(np.zeros((6, 3)) + 0.3)
    assert values[2:4].tolist() == [0.1, 0.5]
    assert np.isnan(values[5])


def test_stacked_qp_needs_equal_limits_and_weights() -> None:
    """The stacked QP takes runs whose limits and weights are equal in value, not only in repr."""
    robot = paper_arm()

    def resolver(limits: list[PositionLimit], weights: QPWeights | None = None) -> QPResolver:
        return QPResolver(robot, formulation="qp", limits=limits, solver="daqp", weights=weights, control_period=1e-3)

    assert stackable([resolver([PositionLimit()]), resolver([PositionLimit()])])
    assert not stackable([resolver([PositionLimit()]), resolver([PositionLimit(0.5)])])
    assert not stackable(
        [resolver([PositionLimit()]), resolver([PositionLimit()], QPWeights(joint=np.array([1.0, 1.0, 2.0])))]
    )


def test_the_batched_engine_samples_each_distinct_reference_once() -> None:
    """Runs with equal circles share a sample; a circle of another radius is sampled for itself."""
    configs = [paper_run("joint_limits", alpha=a) for a in (0.0, -20.0, 0.0, 0.0)]
    setups = [build(c) for c in configs]
    setups[3].trajectory = Circle(np.zeros(2) + 0.3, 0.05, 2.0)
    engine = _Batched(setups, 1e-3, [0.0] * 4, 1)
    assert engine.reference_of.tolist() == [0, 0, 0, 1]
