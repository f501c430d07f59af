"""Robot models: MJCF arms, task spaces, the paper's arm and generated chains."""

from redqp.robots.arm7 import ARM7_HOME, arm7, arm7_xml
from redqp.robots.model import KinematicState, RobotModel
from redqp.robots.paper_arm import AnalyticPaperArm, PaperArmParameters, paper_arm, paper_arm_xml
from redqp.robots.planar import (
    VERTICAL_PLANE_GRAVITY,
    LinkParameters,
    default_planar_links,
    planar_chain,
    planar_chain_xml,
)
from redqp.robots.registry import BUILTIN_ROBOTS, RobotBuilder, builtin_robot, builtin_robot_names
from redqp.robots.taskspace import PlanarPosition, Pose, Position3D, TaskSpace, task_space_from_name

__all__ = [
    "ARM7_HOME",
    "BUILTIN_ROBOTS",
    "VERTICAL_PLANE_GRAVITY",
    "AnalyticPaperArm",
    "KinematicState",
    "LinkParameters",
    "PaperArmParameters",
    "PlanarPosition",
    "Pose",
    "Position3D",
    "RobotBuilder",
    "RobotModel",
    "TaskSpace",
    "arm7",
    "arm7_xml",
    "builtin_robot",
    "builtin_robot_names",
    "default_planar_links",
    "paper_arm",
    "paper_arm_xml",
    "planar_chain",
    "planar_chain_xml",
    "task_space_from_name",
]
