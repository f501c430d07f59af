# Obstacles: the collision limit of the QP outer loops (three forms), the obstacle_distance cost
# for eq. (10), and mink's own CollisionAvoidanceLimit, on one audited plant.
# Regenerate with `make obstacles`:
#   redqp run comparisons/obstacles/comparison.yaml --out comparisons/obstacles --jobs 2 --allow-failures
#
# - post: the paper arm on the joint-limit circle (α = 0) beside a round post (configs/obstacles.yaml).
#   Eq. (10) collides (link 3 from about 3 s); gradient projection of obstacle_distance (α = −1)
#   avoids it through the self-motion without a guarantee; `qp` with each form, `qp_hierarchy`
#   with the limit above the task and mink with its limit (same pairs, d_s, d_i, gain) keep it off.
#   Negative control: `pseudoinverse` collides (link 3 – post).
# - shelf: Menagerie's Kinova Gen3 with a capsule per link (shelf.yaml), position task, reaching
#   in 2 s from home to a point under a shelf, past a box in its elbow's way and a ball moving at
#   0.1 m/s into its upper arm; self-collision on (a second limit on [robot, robot], d_s = 1 cm,
#   and metrics.self_collision in every run). Expected: eq. (10) collides (forearm – box from
#   about 1 s, upper arm – ball near the end); eq. (10) with obstacle_distance and `qp` (damper,
#   cbf) keep every pair clear and track; mink keeps clear of the fixed obstacles, but its limit
#   does not see the ball's velocity, so the ball gets closer than d_s (still no contact).
#   Negative control: `pseudoinverse`.
# - behind: the reference runs through a post: the honest outcome of a constrained loop is
#   lost_tracking (and counted fallbacks for the strict `qp`), not collided; eq. (10) collides.
#   Negative control: `pseudoinverse` (collided, the post in the path).
name: obstacles
description: >-
  The paper arm beside a round post: eq. (10), eq. (10) with the obstacle_distance cost, the QP
  outer loops with the collision limit (damper, discrete_cbf, cbf), the QP hierarchy with the limit
  above the task, and mink with its CollisionAvoidanceLimit; a Kinova Gen3 reaching past a box, a
  shelf and a moving ball with self-collision on; and a target behind a post.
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
  shelf:
    config: shelf.yaml
    grid:
      outer:
        pseudoinverse: {method: pseudoinverse, limits: []}
        pseudoinverse_cost: {method: pseudoinverse, limits: [], alpha: -1.0,
                             cost: {name: obstacle_distance, params: {pairs: [[robot, obstacles], [robot, robot]]}}}
        qp_damper: {method: qp}   # shelf.yaml's two limits
        qp_cbf: {method: qp, limits: [{type: collision, form: cbf, gain: 20.0},
                                      {type: collision, pairs: [[robot, robot]], distance: 0.01, influence: 0.05,
                                       form: cbf, gain: 20.0}]}
        mink: {method: mink, limits: [{type: collision, gain: 0.85},
                                      {type: collision, pairs: [[robot, robot]], distance: 0.01, influence: 0.05,
                                       gain: 0.85}]}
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
