# Soto & Campa, §5, cost (5): move the arm's potential energy with the sign of α.
# The one definition of this experiment: redqp.experiments.paper_run loads this file, and the
# comparisons in comparisons/ refer to it. [PAPER] marks the paper's values, [RECON] the
# reconstructed ones (the paper's circle and Table 1 are lost): see docs/reconstruction.md.
name: potential_energy
experiment: potential_energy
robot:
  builtin: paper_arm              # 3-dof direct-drive planar arm; parameters [RECON]
  params:
    ranges: none                  # [PAPER] no joint ranges here: the reconstructed ones are cost (4)'s
trajectory:                       # [RECON] the whole circle: the paper's definition is lost
  type: circle
  center: [0.35, -0.30]           # [m]
  radius: 0.10                    # [m]
  period: 10.0                    # [s]
  start_angle_deg: 0.0
initial:
  ik: {phi_deg: -90.0, elbow: 1}  # [RECON] IK (15) at the start point
outer:
  method: pseudoinverse           # [PAPER] gradient projection, eq. (10)
  K: 35.0                         # [PAPER] task gain [1/s]
  alpha: 0.0                      # [PAPER] the paper reports α = 0 and α = −0.32 (we also run +0.32)
  cost: potential_energy          # [PAPER] cost (5)
inner:
  kv: [16.0, 16.0, 20.0]          # [PAPER] inner-loop gains Kv [1/s]
control_period: 0.001             # [PAPER] both loops at 1 ms
duration: 20.0                    # [RECON] two turns of the circle [s]
