# Soto & Campa, §5, cost (4): keep the joints away from their limits.
# [PAPER] values are the paper's; [RECON] values are reconstructed (shared/paper/RECONSTRUCTION.md §4),
# the paper's circle and Table 1 being lost. Mirrors redqp.experiments.paper.PAPER_EXPERIMENTS.
name: joint_limits
experiment: joint_limits
robot:
  builtin: paper_arm              # 3-dof direct-drive planar arm; parameters [RECON] (§3)
trajectory:                       # [RECON] centre, radius and start angle; the period is the paper's
  type: circle
  center: [0.30, 0.25]            # [m]
  radius: 0.10                    # [m]
  period: 10.0                    # [s]
  start_angle_deg: 0.0
initial:
  ik: {phi_deg: 135.0, elbow: 1}  # [RECON] IK (15) at the start point: ≈ [355.7°, 13.8°, 125.5°]
outer:
  method: pseudoinverse           # [PAPER] gradient projection, eq. (10)
  K: 35.0                         # [PAPER] task gain [1/s]
  alpha: 0.0                      # [PAPER] the paper reports α = 0 and α = −20
  cost: joint_limits              # [PAPER] cost (4)
inner:
  kv: [20.0, 25.0, 30.0]          # [PAPER] inner-loop gains Kv [1/s]
control_period: 0.001             # [PAPER] both loops at 1 ms
duration: 20.0                    # [PAPER] two periods of the circle [s]
