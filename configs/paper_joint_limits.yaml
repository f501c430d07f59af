# The paper's first experiment (Soto & Campa, §5, cost (4)): the 3-dof planar arm tracks a circle
# while the null-space term of eq. (10) keeps its joints away from their limits, for the paper's
# α = 0 (cost only recorded) and α = −20 (cost minimised).
#
# The experiment itself (arm, circle, start, gains, period, duration) is defined once, in the run
# config packaged with redqp, src/redqp/experiments/paper_joint_limits.yaml, which
# redqp.experiments.paper_run and comparisons/paper load too; this file refers to it, so it never
# drifts from it. Change any setting of it under `set:` (dotted key paths), sweep more under `grid:`.
#
#   redqp run configs/paper_joint_limits.yaml        # into results/paper_joint_limits/
name: paper_joint_limits
description: The paper's joint-limit experiment, cost (4), under eq. (10) for α = 0 and α = −20.
experiments:
  joint_limits:
    config: ../src/redqp/experiments/paper_joint_limits.yaml
    # set: {outer.method: qp, outer.limits: [{type: position}]}   # e.g. the QP outer loop instead
    grid: {outer.alpha: [0, -20]}
