# Menagerie's UR5e as a pose task: the run of ur5e_position.yaml with the tool's orientation held
# too (6 rows on 6 joints: no redundancy left, so α has no self-motion to act on and the
# manipulability, |det J| here, is only recorded). The orientation held is the one at `home`
# (no trajectory.orientation: the tool keeps its orientation at the start).
#
#   redqp run configs/ur5e_pose.yaml                 # into results/ur5e_pose/
name: ur5e_pose
description: Menagerie's UR5e, wrist_3_link tracking a 5 cm circle through its home pose (pose task, not redundant).
experiments:
  ur5e_pose:
    config: ur5e_position.yaml
    set: {robot.task: pose}
