"""Reference trajectories: velocities are the time derivatives of positions."""

from __future__ import annotations

import re

import numpy as np
import pytest

from redqp.errors import InputError
from redqp.trajectories import Circle, FixedPoint, Line

TRAJECTORIES = {
    "circle": Circle([0.3, 0.25], 0.1, 10.0, start_angle=0.3, start_time=0.5),
    "circle3d": Circle([0.4, 0.0, 0.5], 0.1, 4.0, axes=([0, 1, 0], [0, 0, 1])),
    "line": Line([0.05, 0.31], [-0.2, 0.311], 20.0),
    "line_smooth": Line([0.0, 0.0, 0.0], [0.1, 0.2, -0.1], 2.0, start_time=1.0, time_law="smooth"),
    "fixed": FixedPoint([0.1, 0.2]),
}


@pytest.mark.parametrize("name", sorted(TRAJECTORIES))
def test_velocity_is_derivative_of_position(name):
    """ẋ_d equals the central difference of x_d away from switching instants."""
    traj = TRAJECTORIES[name]
    h = 1e-6
    for t in np.linspace(0.1, 2.9, 29):
        if any(abs(t - s) < 1e-3 for s in (0.5, 1.0, 3.0)):
            continue
        fd = (traj.sample(t + h).x_d - traj.sample(t - h).x_d) / (2 * h)
        assert np.allclose(traj.sample(t).xd_dot, fd, atol=1e-6)


def test_circle_stays_on_its_circle_and_starts_at_the_start_angle():
    """Every sample lies at the radius; before the start time it rests at the start point."""
    circle = Circle([0.3, 0.25], 0.1, 10.0, start_time=2.0)
    for t in np.linspace(0, 12, 50):
        assert np.linalg.norm(circle.sample(t).x_d - [0.3, 0.25]) == pytest.approx(0.1)
    assert np.allclose(circle.sample(1.0).x_d, [0.4, 0.25])
    assert np.allclose(circle.sample(1.0).xd_dot, 0.0)


def test_line_reaches_its_end_at_constant_speed():
    """The constant-speed line moves ‖b − a‖/D and stops at b."""
    line = Line([0.0, 0.0], [0.3, 0.4], 5.0)
    assert np.linalg.norm(line.sample(2.0).xd_dot) == pytest.approx(0.1)
    assert np.allclose(line.sample(7.0).x_d, [0.3, 0.4])
    assert np.allclose(line.sample(7.0).xd_dot, 0.0)


def test_smooth_line_starts_and_stops_at_rest():
    """The quintic law has zero velocity at both ends and reaches the end point."""
    line = Line([0.0, 0.0], [0.3, 0.4], 5.0, time_law="smooth")
    assert np.allclose(line.sample(0.0).xd_dot, 0.0)
    assert np.allclose(line.sample(5.0 - 1e-9).xd_dot, 0.0, atol=1e-6)
    assert np.allclose(line.sample(5.0).x_d, [0.3, 0.4])


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: Circle([0.3, 0.2], -0.1, 10.0), "circle radius must be finite and > 0, got -0.1"),
        (lambda: Circle([0.3, 0.2], 0.1, 0.0), "circle period must be finite and > 0, got 0.0"),
        (lambda: Line([0, 0], [1, 1, 1], 1.0), "line end must have 2 entries, got 3"),
        (
            lambda: Line([0, 0], [1, 1], 1.0, time_law="cubic"),
            "unknown time law 'cubic'; allowed: ['constant', 'smooth']",
        ),
        (lambda: FixedPoint([0.0, np.inf]), "fixed point must be finite, got [0.0, inf]"),
    ],
)
def test_bad_trajectory_arguments(build, message):
    """Invalid trajectory parameters raise InputError with a clear message."""
    with pytest.raises(InputError, match=re.escape(message)):
        build()
