"""A generic 7-dof anthropomorphic spatial arm, designed for redqp (``assets/arm7.xml``).

Shoulder (yaw, pitch, roll), elbow, wrist (roll, pitch, roll): joint axes alternate z / y / z /
y / z / y / z, and at ``q = 0`` the arm points straight up. Segments: shoulder 0.30 m above the
base, upper arm 0.38 m, forearm 0.35 m, wrist to flange 0.12 m (0.85 m reach from the shoulder);
link masses 4.0 to 1.0 kg; torque limits ±87 N m (shoulder), ±50 N m (elbow), ±12 N m (wrist);
gravity along −z. Joint ranges are carried as ``jnt_range`` but not enforced by the plant.
"""

from __future__ import annotations

import math
from importlib.resources import files

import numpy as np

from redqp.robots.model import FloatArray, RobotModel
from redqp.robots.taskspace import Position3D, TaskSpace

#: Home configuration [rad]: shoulder pitched 30° forward, elbow 75°, wrist 75°, so the flange
#: points straight down at (0.53, 0, 0.42) m; well inside the limits and far from singularities
#: (condition number of the 6×7 pose Jacobian ≈ 10).
ARM7_HOME: FloatArray = np.array([0.0, math.radians(30.0), 0.0, math.radians(75.0), 0.0, math.radians(75.0), 0.0])


def arm7_xml() -> str:
    """The MJCF text of the arm, read from the package data."""
    return files("redqp.robots").joinpath("assets", "arm7.xml").read_text(encoding="utf-8")


def arm7(task: TaskSpace | None = None) -> RobotModel:
    """The 7-dof arm as a :class:`RobotModel` named ``arm7`` (joints ``q1 … q7``, site ``ee``).

    Args:
        task: Task space; default the 3-D position of the flange, :class:`Position3D`.
    """
    return RobotModel.from_xml(arm7_xml(), site="ee", task=task or Position3D(), name="arm7")
