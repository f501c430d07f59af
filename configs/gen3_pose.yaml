# Kinova Gen3 (7 dof) from MuJoCo Menagerie (robots/menagerie/gen3_nomesh.xml): joints 1, 3, 5, 7
# are continuous (no range), 2, 4, 6 have one. Pose task (6 rows): 1 redundant degree of freedom.
name: gen3_pose
experiment: gen3_pose
robot:
  mjcf: ../robots/menagerie/gen3_nomesh.xml
  site: pinch_site                # the file's tool site, between the (absent) gripper's fingers
  task: pose                      # position [m] and orientation (rotation-vector error [rad])
trajectory:
  type: circle                    # 5 cm radius in the vertical y-z plane, one turn per 2 s
  center: [0.45666519, -0.048649899, 0.433724312]  # f(home) − 0.05 ŷ: the circle starts at f(home)
  radius: 0.05
  period: 2.0
  axes: [[0, 1, 0], [0, 0, 1]]
  orientation:
    type: constant
    quat: [0.5, 0.5, 0.5, 0.5]    # [w, x, y, z]: the tool's orientation at home, held on the circle
initial:
  keyframe: home
outer:
  method: pseudoinverse
  K: 35.0
  cost: manipulability            # w of the full 6 x 7 pose Jacobian [m³]
inner:
  kv: 20.0
  model: mujoco
control_period: 0.002             # = the file's timestep
duration: 4.0
transient: 1.0
