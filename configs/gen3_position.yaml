# Menagerie's Kinova Gen3 as a 3-D position task (3 rows, 4 redundant degrees of freedom): the
# pose run of gen3_pose.yaml (same arm, tool, circle, start and loops) with the orientation rows
# dropped. comparisons/arms runs it the same way.
#
#   redqp run configs/gen3_position.yaml             # into results/gen3_position/
name: gen3_position
description: Menagerie's Kinova Gen3, pinch_site tracking a 5 cm circle through its home position (position task).
experiments:
  gen3_position:
    config: gen3_pose.yaml
    set: {robot.task: position, trajectory.orientation: null}
