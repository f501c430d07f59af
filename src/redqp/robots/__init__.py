"""Robot models: MJCF arms, task spaces, the paper's arm and generated chains."""

from redqp.robots.model import KinematicState, RobotModel
from redqp.robots.taskspace import PlanarPosition, Pose, Position3D, TaskSpace, task_space_from_name

__all__ = ["KinematicState", "PlanarPosition", "Pose", "Position3D", "RobotModel", "TaskSpace", "task_space_from_name"]
