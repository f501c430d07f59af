# Soto & Campa, §5, cost (6): raise the manipulability along a straight line.
# The one definition of this experiment: redqp.experiments.paper_run loads this file, and the
# comparisons in comparisons/ refer to it. [PAPER] marks the paper's values, [RECON] the
# reconstructed ones (the arm's parameters; Table 1 is lost): see docs/reconstruction.md.
name: manipulability
experiment: manipulability
robot:
  builtin: paper_arm              # 3-dof direct-drive planar arm; parameters [RECON]
  params:
    ranges: none                  # [PAPER] no joint ranges here: the reconstructed ones are cost (4)'s
trajectory:
  type: line
  start: initial                  # starts at f(q0) = (0.0546, 0.3110) m [PAPER, transposed to our axes]
  end: [-0.2, 0.311]              # [PAPER] the paper's (0.311, −0.2), transposed (docs/reconstruction.md)
  duration: 20.0                  # [PAPER] constant speed over 20 s
  time_law: constant
initial:
  q_deg: [270.0, 175.0, 0.0]      # [PAPER] q0
outer:
  method: pseudoinverse           # [PAPER] gradient projection, eq. (10)
  K: 35.0                         # [PAPER] task gain [1/s]
  alpha: 0.0                      # [PAPER] the paper reports α = 0 and α = 45
  cost: manipulability            # [PAPER] cost (6)
inner:
  kv: [16.0, 20.0, 20.0]          # [PAPER] inner-loop gains Kv [1/s]
control_period: 0.001             # [PAPER] both loops at 1 ms
duration: 20.0                    # [PAPER] tracking time [s]
