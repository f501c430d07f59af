# Obstacles: the collision limit of the QP outer loops (three forms), the obstacle_distance cost
# for eq. (10), and mink's own CollisionAvoidanceLimit, on one audited plant.
# Regenerate with `make obstacles`:
#   redqp run comparisons/obstacles/comparison.yaml --out comparisons/obstacles --jobs 2 --allow-failures
#
# - post: the paper arm on the joint-limit circle (α = 0) beside a round post (configs/obstacles.yaml).
#   Eq. (10) collides (link 3 from about 3 s); gradient projection of obstacle_distance (α = −1)
#   avoids it through the self-motion without a guarantee; `qp` with each form, `qp_hierarchy`
#   with the limit above the task and mink with its limit (same pairs, d_s, d_i, gain) keep it off.
# - behind: the reference runs through a post: the honest outcome of a constrained loop is
#   lost_tracking (and counted fallbacks for the strict `qp`), not collided; eq. (10) collides.
# Every scene's negative control is its pseudoinverse run.
name: obstacles
description: >-
  The paper arm beside a round post: eq. (10), eq. (10) with the obstacle_distance cost, the QP
  outer loops with the collision limit (damper, discrete_cbf, cbf), the QP hierarchy with the limit
  above the task, and mink with its CollisionAvoidanceLimit; and a target behind a post.
experiments:
  post:
    config: ../../configs/obstacles.yaml
    grid:
      outer:
        pseudoinverse: {method: pseudoinverse, limits: []}
        pseudoinverse_cost: {method: pseudoinverse, limits: [], alpha: -1.0,
                             cost: {name: obstacle_distance, params: {influence: 0.10}}}
        qp_damper: {method: qp, limits: [{type: collision, form: damper, gain: 1.0}]}
        qp_discrete_cbf: {method: qp, limits: [{type: collision, form: discrete_cbf, gain: 0.02}]}
        qp_cbf: {method: qp, limits: [{type: collision, form: cbf, gain: 20.0}]}
        qp_hierarchy_damper: {method: qp_hierarchy, limits: [{type: collision, form: damper, gain: 1.0}]}
        mink: {method: mink, limits: [{type: collision, gain: 0.85}]}
  behind:
    config: behind.yaml
    grid:
      outer:
        pseudoinverse: {method: pseudoinverse, limits: []}
        qp_damper: {method: qp, limits: [{type: velocity, max: 2.0}, {type: collision}]}
        qp_soft_damper: {method: qp_soft, limits: [{type: velocity, max: 2.0}, {type: collision}]}
report:
  sections: [summary, status, metadata, metrics, collisions, figures]
  figures: [error, joints, strobe]
