# Menagerie's Franka Panda as a pose task: the run of panda_position.yaml (the seven arm joints,
# the fingers frozen, the tool 0.1034 m from the hand) holding the tool's orientation at `home`
# too: 6 rows on 7 joints, 1 redundant degree of freedom.
#
#   redqp run configs/panda_pose.yaml                # into results/panda_pose/
name: panda_pose
description: Menagerie's Franka Panda, tool between the fingertips tracking a 5 cm circle through its home pose (pose task).
experiments:
  panda_pose:
    config: panda_position.yaml
    set: {robot.task: pose}
