# The tightened-limit case: the paper's joint-limit experiment with joint 3's upper limit lowered
# from 150° to 130°, at α = 0 (nothing pulls the joints from their limits). Eq. (10) ignores
# ranges and takes q3 to about 153°; the QP outer loop with the position limit holds it at 130°
# once per turn of the circle, and the report's `tight` section shows each tightened joint's
# violation next to its range (comparisons/paper has this case under four outer loops).
#
# The experiment is the packaged src/redqp/experiments/paper_joint_limits.yaml; only the range
# and the outer loops are set here.
#
#   redqp run configs/joint_limits_tight.yaml        # into results/joint_limits_tight/
name: joint_limits_tight
description: The joint-limit experiment with q3 ≤ 130°, under eq. (10) and under the QP with the position limit.
experiments:
  joint_limits_tight:
    config: ../src/redqp/experiments/paper_joint_limits.yaml
    set: {robot.limits_deg: {q3: [-150, 130]}}   # [deg] by joint name; the others keep theirs
grid:
  outer.method: [pseudoinverse, qp]
overrides:
  - when: {outer.method: qp}
    set: {outer.limits: [{type: position}]}    # the joint ranges as QP constraints
