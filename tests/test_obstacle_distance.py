"""The obstacle_distance cost: its barrier, its exact gradient, and gradient projection away from a post."""

from __future__ import annotations

import numpy as np
import pytest

from collision_scenes import scene_run
from redqp.compose.build import build, run
from redqp.costs import cost_from_name
from redqp.costs.obstacle_distance import ObstacleDistance
from redqp.resolvers.qp.collision import CollisionLimit
from redqp.results.metrics import compute_metrics
from redqp.status import RunStatus

#: Links 2 and 3 at 8.3 and 3.1 cm from the post [deg] (see test_collision_limit).
NEAR_DEG = (367.38, 18.02, 121.65)


def _robot():
    return build(scene_run("pseudoinverse", duration=1.0)).robot


def test_the_value_is_the_cubic_barrier_of_each_pair_within_the_influence_distance() -> None:
    robot, q = _robot(), np.radians(NEAR_DEG)
    limit = CollisionLimit(influence=1.0)  # the pairs' distances, all below 1 m
    limit.evaluate(robot, q, np.zeros(3), 1e-3)
    d = limit.last_distance
    cost = ObstacleDistance(influence=0.10)
    expected = sum((1.0 - dk / 0.10) ** 3 for dk in d if dk < 0.10)
    assert cost.value(robot, q) == pytest.approx(expected, rel=1e-12)
    assert 0.0 < expected < 2.0  # two pairs inside, neither touching
    assert ObstacleDistance(influence=0.02).value(robot, q) == 0.0  # every pair beyond 2 cm


@pytest.mark.parametrize("influence", [0.05, 0.10, 0.20])
def test_the_gradient_is_exact(influence: float) -> None:
    """∇H against central differences of H (the witness-point Jacobians of the distances)."""
    robot, q = _robot(), np.radians(NEAR_DEG)
    cost = ObstacleDistance(influence=influence)
    grad = cost.gradient(robot, q)
    eps = 1e-6
    fd = np.array([(cost.value(robot, q + eps * e) - cost.value(robot, q - eps * e)) / (2 * eps) for e in np.eye(3)])
    assert np.abs(grad).max() > 0.1
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-8)


def test_the_barrier_is_smooth_at_the_influence_distance() -> None:
    """H and ∇H vanish continuously as the closest pair reaches d_i (C²: b, b', b'' are 0 there)."""
    robot, q = _robot(), np.radians(NEAR_DEG)
    limit = CollisionLimit(influence=1.0)
    limit.evaluate(robot, q, np.zeros(3), 1e-3)
    d_min = float(limit.last_distance.min())
    just_inside = ObstacleDistance(influence=d_min * (1 + 1e-4))
    assert 0.0 < just_inside.value(robot, q) < 1e-11
    assert np.abs(just_inside.gradient(robot, q)).max() < 1e-5


def test_the_cost_by_name_takes_its_pairs_and_influence() -> None:
    robot = _robot()
    cost = cost_from_name("obstacle_distance", robot, pairs=[["link3", "post"]], influence=0.05)
    assert isinstance(cost, ObstacleDistance)
    assert cost.pairs == [["link3", "post"]]
    assert repr(cost) == "ObstacleDistance(pairs=[['link3', 'post']], influence=0.05)"


@pytest.mark.slow
def test_gradient_projection_with_the_cost_keeps_the_arm_off_the_post() -> None:
    """α < 0 descends H through the self-motion: the post the pseudoinverse hits at α = 0 is missed, tracking kept."""
    config = scene_run("pseudoinverse", duration=6.0, **{"outer.cost": "obstacle_distance", "outer.alpha": -1.0})
    trace = run(config)
    metrics = compute_metrics(trace, config.transient)
    assert metrics.min_distance > 0.02
    assert metrics.max_error < 1e-5
    assert not trace.meta["collision"]["collided"]
    assert trace.status is RunStatus.OK
