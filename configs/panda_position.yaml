# Franka Emika Panda from MuJoCo Menagerie (robots/menagerie/panda_nomesh.xml, the published file
# with its hand, without its meshes): 7 arm joints (affine position servos, damping 1 N m s/rad,
# implicit integrator) and two finger slide joints coupled by a tendon. The run controls the
# seven arm joints (robot.joints); the fingers are frozen at their reference position (closed),
# their tendon, equality and actuator removed, their masses kept. 3-D position task: 4 redundant
# degrees of freedom.
name: panda_position
experiment: panda_position
robot:
  mjcf: ../robots/menagerie/panda_nomesh.xml
  joints: [joint1, joint2, joint3, joint4, joint5, joint6, joint7]
  body: hand                      # tool frame: the hand's origin moved along its z axis ...
  offset: [0.0, 0.0, 0.1034]      # ... by 0.1034 m, between the fingertips (the file has no site)
  task: position
trajectory:
  type: circle                    # 5 cm radius in the vertical y-z plane, one turn per 2 s
  center: [0.554499478, -0.05, 0.521102429]  # f(home) − 0.05 ŷ: the circle starts at f(home)
  radius: 0.05
  period: 2.0
  axes: [[0, 1, 0], [0, 0, 1]]
initial:
  keyframe: home
outer:
  method: pseudoinverse
  K: 35.0
  cost: manipulability            # w = sqrt(det(J Jᵀ)) of the 3 x 7 position Jacobian [m³]
inner:
  kv: 20.0
  model: mujoco
control_period: 0.002             # = the file's timestep
duration: 4.0
transient: 1.0
