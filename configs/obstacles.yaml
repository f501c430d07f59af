# The paper's arm on its joint-limit circle beside a round post, kept clear by the QP outer loop's
# collision limit. Copy it and run `redqp run obstacles.yaml`; every run with obstacles is audited
# on the plant (results.csv: min_distance, contact_time; status collided if anything touched).
name: obstacles
experiment: post
robot:
  builtin: paper_arm              # planar 3-dof arm; with obstacles its links collide (capsules, r = 2 cm)
scene:
  obstacles:                      # fixed, or moving with `velocity: [vx, vy, vz]` [m/s]
    - {name: post, type: cylinder, fromto: [0.55, 0.30, -0.1, 0.55, 0.30, 0.1], radius: 0.03}
trajectory:                       # under eq. (10) at α = 0, link 3 hits the post after 3 s
  type: circle
  center: [0.30, 0.25]            # [m]
  radius: 0.10                    # [m]
  period: 10.0                    # [s]
initial:
  ik: {phi_deg: 135.0, elbow: 1}
outer:
  method: qp                      # qp, qp_soft, qp_slack, qp_hierarchy (or mink: its own limit)
  K: 35.0
  limits:
    - type: collision
      pairs: [[robot, obstacles]] # groups: robot, obstacles, a body or geom name, or a list of them
      distance: 0.02              # d_s [m]: the gap kept
      influence: 0.10             # d_i [m]: pairs farther apart are not constrained
      form: damper                # damper (gain ξ [m/s]), discrete_cbf (γ in (0, 1]), cbf (γ [1/s])
      gain: 1.0
    # - {type: velocity, max: 3.0}  # a speed bound keeps each period's motion below d_i − d_s
inner:
  kv: [20.0, 25.0, 30.0]
control_period: 0.001
duration: 10.0                    # one turn
