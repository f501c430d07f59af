"""Reference trajectories ``x_d(t)``, ``ẋ_d(t)``."""

from redqp.trajectories.base import Trajectory, TrajectorySample
from redqp.trajectories.curves import Circle, FixedPoint, Line

__all__ = ["Circle", "FixedPoint", "Line", "Trajectory", "TrajectorySample"]
