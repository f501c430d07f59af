# The robustness comparison: the paper's joint-limit experiment under model errors and
# disturbances, five outer loops, Monte Carlo over seeds where something is random. Regenerate with
# `make robustness`:
#   redqp run comparisons/robustness/comparison.yaml --out comparisons/robustness --jobs 2
# The explanations in the report (the paragraphs marked "Why") are hand-written in notes.md next
# to this file; every other sentence of the report is computed from results.csv.
name: robustness
description: >-
  Soto & Campa's joint-limit experiment (cost (4), reconstructed parameters, 10 s: one turn of the
  circle) with one model error or disturbance at a time, under the pseudoinverse of eq. (10), its
  damped variant, the strict and soft QP outer loops with the joint-position limit, and mink with
  its configuration limit. α = −20 is the paper's value; there no joint limit binds, so the QP
  loops and mink compute eq. (10). α = 0 is added because there the pseudoinverse leaves the
  joint range (q1 passes 360°) and the QP loops and mink hold the limit, which is where the
  methods differ. Random model
  errors and sensor noise are drawn from the run's seed (8 seeds); the other scenarios are
  deterministic and run once.
base:
  duration: 10.0
  # The study's tracking tolerance: 1 cm, a tenth of the circle's 0.1 m radius. The default 1 mm
  # (three orders above the micrometres of the exact model) judges the paper's runs; every model
  # error, the Coulomb friction and the encoder here exceed it by design (0.2 to 6.3 mm in the
  # committed results). 1 cm separates those runs, which still follow the circle with a degraded
  # error, from the tightest torque limits, where the arm leaves the path: 18 to 19 mm under the
  # pseudoinverse loops (the saturated joints fall behind and catch up), 374 mm under the QP loops
  # and mink (they do not come back).
  metrics.tracking_tolerance: 0.01
experiments:
  nominal:
    config: ../../src/redqp/experiments/paper_joint_limits.yaml
  # The inner loop's model with each body's mass, principal inertia and centre-of-mass offset
  # scaled by 1 + e·u, u ~ U(−1, 1) drawn per body and parameter from the seed.
  model_10:
    config: ../../src/redqp/experiments/paper_joint_limits.yaml
    set: {inner.model: perturbed, inner.perturbation: {mass: 0.1, inertia: 0.1, com: 0.1, random: true}}
    grid: {seed: [0, 1, 2, 3, 4, 5, 6, 7]}
  model_20:
    config: ../../src/redqp/experiments/paper_joint_limits.yaml
    set: {inner.model: perturbed, inner.perturbation: {mass: 0.2, inertia: 0.2, com: 0.2, random: true}}
    grid: {seed: [0, 1, 2, 3, 4, 5, 6, 7]}
  # Friction in the plant only (the inner loop's model has none): about 1 % (viscous, per rad/s)
  # and 2 % (Coulomb) of each motor's rated torque (200, 30, 4 N m).
  viscous:
    config: ../../src/redqp/experiments/paper_joint_limits.yaml
    set: {plant.friction.viscous: [2.0, 0.3, 0.04]}
  coulomb:
    config: ../../src/redqp/experiments/paper_joint_limits.yaml
    set: {plant.friction.coulomb: [4.0, 0.6, 0.08]}
  # What the controllers measure: a 12-bit encoder (4096 counts per turn); white noise of 0.01°
  # on positions and 0.5 °/s on velocities; the measurement one control period (1 ms) late.
  quantisation:
    config: ../../src/redqp/experiments/paper_joint_limits.yaml
    set: {plant.sensor.resolution_deg: 0.088}
  noise:
    config: ../../src/redqp/experiments/paper_joint_limits.yaml
    set: {plant.sensor.position_noise_deg: 0.01, plant.sensor.velocity_noise_deg: 0.5}
    grid: {seed: [0, 1, 2, 3, 4, 5, 6, 7]}
  delay:
    config: ../../src/redqp/experiments/paper_joint_limits.yaml
    set: {plant.sensor.delay_steps: 1}
  # Motor torque limits below the nominal runs' peaks (40.4, 9.5, 0.59 N m at α = 0): mild, the
  # peaks are clipped; tight, joints 1 and 2 cannot follow the circle's demand.
  torque_limits:
    config: ../../src/redqp/experiments/paper_joint_limits.yaml
    set: {plant.torque_limits: [34.0, 7.5, 0.6]}
  torque_limits_tight:
    config: ../../src/redqp/experiments/paper_joint_limits.yaml
    set: {plant.torque_limits: [33.0, 7.0, 0.6]}
grid:
  outer.method: [pseudoinverse, damped_pseudoinverse, qp, qp_soft, mink]
  outer.alpha: [-20, 0]
overrides:
  - when: {outer.method: [qp, qp_soft, mink]}
    set: {outer.limits: [{type: position}]}
# The study is in its tables and Monte Carlo intervals; per scenario the report draws the figures
# notes.md speaks of: the task error, the joint angles (the drift past the ranges) and the torques
# (the saturations and spikes), not the difference, cost and stroboscopic figures.
report:
  figures: [error, joints, torques]
