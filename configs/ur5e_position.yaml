# Universal Robots UR5e from MuJoCo Menagerie (robots/menagerie/ur5e_nomesh.xml, the published
# file without its meshes): 6 joints, 3-D position task, so 3 redundant degrees of freedom
# (2 that move the tool point: the wrist_3_link origin lies on the last joint's axis).
name: ur5e_position
experiment: ur5e_position
robot:
  mjcf: ../robots/menagerie/ur5e_nomesh.xml
  body: wrist_3_link              # tool frame: the origin of the last link (the file has no site)
  task: position                  # (x, y, z) of the tool point [m]
trajectory:
  type: circle                    # 5 cm radius in the horizontal plane, one turn per 2 s
  center: [0.441998931, 0.133998193, 0.588000367]  # f(home) − 0.05 x̂: the circle starts at f(home)
  radius: 0.05
  period: 2.0
  axes: [[1, 0, 0], [0, 1, 0]]
initial:
  keyframe: home                  # the file's keyframe: tracking starts on the circle, at rest
outer:
  method: pseudoinverse
  K: 35.0
  cost: manipulability            # w = sqrt(det(J Jᵀ)) of the 3 x 6 position Jacobian [m³]
inner:
  kv: 20.0
  model: mujoco                   # the exact model (the file itself)
control_period: 0.002             # = the file's <option timestep="0.002">: one plant step per period
duration: 4.0                     # two turns
transient: 1.0
