# The Monte Carlo study: the paper's joint-limit experiment (10 s, one turn of the circle) with a
# random error in the inner loop's model and sensor noise, four outer loops, 63 seeds per setting:
# 4 methods x 2 alpha x 2 error levels x 63 seeds = 1008 runs. Regenerate with `make montecarlo`:
#   redqp run comparisons/montecarlo/comparison.yaml --out comparisons/montecarlo --jobs 2 --allow-failures
# The report shows distributions over the seeds (quantiles, ECDFs, statuses), not only means.
name: montecarlo
description: >-
  Soto & Campa's joint-limit experiment (cost (4), reconstructed parameters, 10 s: one turn of the
  circle) with the inner loop's model wrong and the sensors noisy, under the pseudoinverse of
  eq. (10), its damped variant and the strict and soft QP outer loops with the joint-position limit,
  at α = −20 (the paper's value) and α = 0. Each seed draws, per body, the inner model's mass,
  principal inertia and centre-of-mass errors (up to 10 % or 20 %) and the white sensor noise
  (0.01° on positions, 0.5 °/s on velocities); 63 seeds per method, α and error level, 1008 runs.
base:
  duration: 10.0
  # the sensor noise of the robustness study's `noise` scenario
  plant.sensor.position_noise_deg: 0.01
  plant.sensor.velocity_noise_deg: 0.5
  # the metrics use every control step; the trace (not committed) keeps every 50th, 50 ms apart:
  # about 17 kB a run instead of 0.85 MB
  trace.every: 50
  # The study's tracking tolerance: 1 cm, a tenth of the circle's 0.1 m radius, as in the
  # robustness study. The default 1 mm judges the exact-model paper runs (micrometres); model errors
  # of 10 % and 20 % exceed it by design (median largest error 1.4 and 2.6 mm in the committed
  # results). Below 1 cm a run still follows the circle with a degraded error; the few runs above
  # it (3 of 1008, 12 to 14 mm) leave the path for a moment, which the status table then says.
  metrics.tracking_tolerance: 0.01
experiments:
  # The inner loop's model with each body's mass, principal inertia and centre-of-mass offset
  # scaled by 1 + e·u, u ~ U(−1, 1) drawn per body and parameter from the seed.
  model_10:
    config: ../../src/redqp/experiments/paper_joint_limits.yaml
    set: {inner.model: perturbed, inner.perturbation: {mass: 0.1, inertia: 0.1, com: 0.1, random: true}}
  model_20:
    config: ../../src/redqp/experiments/paper_joint_limits.yaml
    set: {inner.model: perturbed, inner.perturbation: {mass: 0.2, inertia: 0.2, com: 0.2, random: true}}
grid:
  outer.method: [pseudoinverse, damped_pseudoinverse, qp, qp_soft]
  outer.alpha: [-20, 0]
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38, 39, 40, 41, 42, 43, 44, 45, 46, 47, 48, 49, 50, 51, 52, 53, 54, 55, 56, 57, 58, 59, 60, 61, 62]
overrides:
  - when: {outer.method: [qp, qp_soft]}
    set: {outer.limits: [{type: position}]}
report:
  sections: [summary, status, distributions, montecarlo, execution, metadata]
  distributions:
    metrics: [max_error, rms_error, cost_final, max_limit_violation]
    figures: [max_error, max_limit_violation]
