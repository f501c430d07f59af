# The paper's third experiment (Soto & Campa, §5, cost (6)): the planar arm follows a straight
# line from its start q0 = [270°, 175°, 0°] while the null-space term of eq. (10) raises its
# manipulability w = sqrt(det(J Jᵀ)) [m²], for the paper's α = 0 and α = 45.
#
# The experiment is defined once, in src/redqp/experiments/paper_manipulability.yaml (the
# packaged run config redqp.experiments.paper_run and comparisons/paper load); this file refers
# to it. Change any setting under `set:` (dotted key paths), sweep more under `grid:`.
#
#   redqp run configs/paper_manipulability.yaml      # into results/paper_manipulability/
name: paper_manipulability
description: The paper's manipulability experiment, cost (6), under eq. (10) for α = 0 and α = 45.
experiments:
  manipulability:
    config: ../src/redqp/experiments/paper_manipulability.yaml
    # set: {outer.method: damped_pseudoinverse}                   # e.g. damped least squares
    grid: {outer.alpha: [0, 45]}
