# Menagerie's Kinova Gen3 (one capsule per link: robots/menagerie/gen3_capsules.xml) reaching from
# its home position to a point under a shelf, past a box that its elbow sweeps through and a ball
# that moves into its upper arm. Position task: 4 redundant degrees of freedom to go around with.
# Self-collision is on: the QP's second collision limit keeps the links 1 cm apart and the plant
# audits the robot's own pairs.
name: shelf
experiment: shelf
robot:
  mjcf: ../../robots/menagerie/gen3_capsules.xml
  site: pinch_site
  task: position
scene:
  obstacles:
    - {name: box, type: box, pos: [0.17, 0.14, 0.62], size: [0.04, 0.04, 0.04]}        # in the elbow's way
    - {name: shelf, type: box, pos: [0.33, 0.42, 0.40], size: [0.10, 0.08, 0.01]}      # above the target
    - {name: ball, type: sphere, pos: [0.10, 0.32, 0.50], radius: 0.04, velocity: [0.0, -0.1, 0.0]}  # at the upper arm
trajectory: {type: line, end: [0.30, 0.40, 0.30], duration: 2.0}   # from the tool at home, (0.457, 0.001, 0.434)
initial: {keyframe: home}
outer:
  method: qp
  K: 35.0
  limits:
    - {type: collision}                                        # robot–obstacles: damper, d_s = 2 cm, d_i = 10 cm, ξ = 1 m/s
    - {type: collision, pairs: [[robot, robot]], distance: 0.01, influence: 0.05}   # self-collision
inner: {kv: 20.0}
metrics: {self_collision: true}   # audit the robot's own pairs in every run, the pseudoinverse's too
control_period: 0.002             # = the file's timestep
duration: 2.5
transient: 0.5
