# The paper comparison: Soto & Campa's three experiments, plus a tightened joint limit, under
# four outer loops and the paper's α values, all on the reconstructed parameters of
# docs/reconstruction.md. The experiments are the run configs packaged with redqp (the files
# redqp.experiments.paper_run loads). `make demo` runs it into results/paper (not tracked by git);
# `make paper` regenerates the committed results next to this file:
#   redqp run comparisons/paper/comparison.yaml --out comparisons/paper --jobs 2
name: paper
description: >-
  Soto & Campa's three experiments (joint-limit distance, potential energy, manipulability) and a
  tightened-limit variant, each under the paper's pseudoinverse outer loop, two QP outer loops and
  mink, for the paper's α values. Parameters the paper does not give are reconstructed.
experiments:
  joint_limits:
    config: ../../src/redqp/experiments/paper_joint_limits.yaml
    grid: {outer.alpha: [0, -20]}
  potential_energy:
    config: ../../src/redqp/experiments/paper_potential_energy.yaml
    grid: {outer.alpha: [0, -0.32, 0.32]}
  manipulability:
    config: ../../src/redqp/experiments/paper_manipulability.yaml
    grid: {outer.alpha: [0, 45]}
  joint_limits_tight:
    # The joint-limit experiment with joint 3's upper limit lowered from 150° to 130°. With α = 0
    # the pseudoinverse drives q3 to 153.1° (and q1 to 375.8°) on the plant. Under `qp`, `qp_soft`
    # and mink the tightened joint binds: q3 sits at 130° from 5.6 s to 6.8 s and from 16.0 s to
    # 16.8 s of tracking (once per turn of the circle); before that q1 sits at its 360° bound
    # from 0.7 s to 3.8 s. With α = −20 q3 falls from its start, 125.5°, and nothing binds.
    # (At 140°, the old value, q1's bound held the arm and q3 never exceeded 134.2°.)
    config: ../../src/redqp/experiments/paper_joint_limits.yaml
    set: {robot.limits_deg: {q3: [-150, 130]}}
    grid: {outer.alpha: [0, -20]}
grid:
  outer.method: [pseudoinverse, qp, qp_soft, mink]
overrides:
  # The reconstructed joint ranges belong to the joint-limit cost (4): in the two joint-limit
  # experiments the QP outer loops take the position limit as a constraint and mink its
  # configuration limit. The potential-energy and manipulability experiments run the arm without
  # joint ranges (`robot.params.ranges: none` in their run configs: the paper gives none there),
  # so nothing binds and the QP must reproduce the pseudoinverse.
  - when: {experiment: [joint_limits, joint_limits_tight], outer.method: [qp, qp_soft, mink]}
    set: {outer.limits: [{type: position}]}
report:
  # One video per experiment (figures/<experiment>_video.mp4, its poster .png): the methods side by
  # side, one row per α; rendered where the traces are, kept as they are in a clone without them.
  video: auto
