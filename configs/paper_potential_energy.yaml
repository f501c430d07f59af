# The paper's second experiment (Soto & Campa, §5, cost (5)): the planar arm tracks a circle while
# the null-space term of eq. (10) lowers (α < 0) or raises (α > 0) its potential energy; the paper
# reports α = 0 and α = −0.32, and its text describes the energy rising for α > 0, so +0.32 too.
#
# The experiment is defined once, in src/redqp/experiments/paper_potential_energy.yaml (the
# packaged run config redqp.experiments.paper_run and comparisons/paper load); this file refers
# to it. Change any setting under `set:` (dotted key paths), sweep more under `grid:`.
#
#   redqp run configs/paper_potential_energy.yaml    # into results/paper_potential_energy/
name: paper_potential_energy
description: The paper's potential-energy experiment, cost (5), under eq. (10) for α = 0, −0.32 and +0.32.
experiments:
  potential_energy:
    config: ../src/redqp/experiments/paper_potential_energy.yaml
    # set: {duration: 10.0}                                       # e.g. one turn of the circle
    grid: {outer.alpha: [0, -0.32, 0.32]}
