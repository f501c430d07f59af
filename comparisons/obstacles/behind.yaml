# A target behind an obstacle: the reference runs from the circle's start straight through a post.
# A loop that keeps the post clear cannot track it: lost_tracking is the honest outcome, not collided.
name: behind
experiment: behind
robot: {builtin: paper_arm}
scene:
  obstacles:
    - {name: post, type: cylinder, fromto: [0.30, 0.25, -0.1, 0.30, 0.25, 0.1], radius: 0.03}
trajectory: {type: line, end: [0.20, 0.25], duration: 1.5}   # from the tool's start, (0.40, 0.25)
initial: {q_deg: [355.71148762, 13.80751044, 125.48100194]}  # IK (15) at (0.40, 0.25), φ = 135°
outer:
  method: qp
  K: 35.0
  limits:
    - {type: velocity, max: 2.0}  # keeps each period's motion well below d_i − d_s
    - {type: collision}           # damper, d_s = 2 cm, d_i = 10 cm, ξ = 1 m/s
inner: {kv: [20.0, 25.0, 30.0]}
control_period: 0.001
duration: 3.0
transient: 0.1
