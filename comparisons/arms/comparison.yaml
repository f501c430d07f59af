# Three published arms from MuJoCo Menagerie, unmodified but for their meshes: the UR5e
# (robots/menagerie/ur5e_nomesh.xml), the Kinova Gen3 (robots/menagerie/gen3_nomesh.xml) and
# the Franka Panda with its hand (robots/menagerie/panda_nomesh.xml; its two finger joints are
# frozen, see configs/panda_position.yaml).
# Regenerate with `make arms`:
#   redqp run comparisons/arms/comparison.yaml --out comparisons/arms --jobs 2
#
# What is compared, and why these choices:
# - The task. Each arm starts at rest at its file's keyframe `home` (initial.keyframe) and its
#   tool tracks a 5 cm circle through the tool's home position, one turn per 2 s, for 4 s (two
#   turns; the error metrics skip the first second). UR5e: the origin of `wrist_3_link` (the file
#   has no site), 3-D position, in the horizontal plane; 6 joints, 3 redundant. Gen3: the file's
#   `pinch_site`, in the vertical y-z plane, as a 3-D position task (4 redundant) and as a pose
#   task holding the home orientation (6 rows, 1 redundant). The run configs (configs/ur5e_position.yaml,
#   configs/gen3_pose.yaml, configs/panda_position.yaml) hold everything else; this file only
#   sweeps them.
# - The plant. The files' own physics: their damping (UR5e 200 and 15 N m s/rad; the Gen3 has
#   none), armature, integrator (UR5e Euler, Gen3 implicitfast) and 2 ms timestep. Their position
#   servos are not simulated: each joint gets a torque input bounded by the servo's forcerange
#   (UR5e 150/28 N m, Gen3 105/52 N m), and torques are clipped there (plant.saturate). The
#   control period is the file's timestep, 2 ms, so one plant step per period. At 2 ms the
#   error is already in micrometres (16 µm UR5e, 14 µm Gen3 position, 15 µm and 15 µrad Gen3 pose, about
#   half that at 1 ms), so the files' timestep is kept.
# - The inner loop: model-based with the exact model (the file itself, inner.model: mujoco),
#   compensating the files' damping (inner.passive, the default), Kv = 20 1/s. Outer gain
#   K = 35 1/s.
# - The outer loops: eq. (10) (pseudoinverse), its damped variant, the strict and soft QP with
#   the joint-position limit, and mink with its configuration limit (gain 0.95). The Gen3's four
#   continuous joints have no range and so no limit; neither arm comes near a limit on this
#   circle, so the limited loops compute the same step as eq. (10) and the table shows what
#   each formulation costs (time per step, residual error), not how it handles a binding limit.
#   qp_soft is damped least squares around the secondary step s = α∇w, with damping λ² = 1/Wt;
#   its default Wt = 1e4 leaves a task residual of about λ² (JJᵀ)⁻¹ (u − J s), which with s of
#   several rad/s (α = 100) is 0.06-0.11 mm of error here. Wt = 1e6 (λ = 1 mm/rad) brings it
#   back to the micrometres of the other loops.
# - The secondary task: manipulability w = sqrt(det(J Jᵀ)) of the task Jacobian (for the pose
#   task the full 6-row Jacobian; unit m³ in all three experiments). α = 0 only records it;
#   α = 100 climbs it in the null space. α was chosen from a sweep over 1 … 3000 (pseudoinverse):
#   at 100 the tracking error is unchanged (within 1 µm), no torque saturates and the joint
#   speeds stay below 1.4 rad/s, and the rise of the final w over α = 0 is 99 % (UR5e), 99.9 %
#   (Gen3 position) and 75 % (Gen3 pose) of the rise at α = 3000; from 1000 on the self-motion
#   reaches several rad/s, and at 3000 the UR5e saturates. How much w can rise is set by the
#   posture: at the home keyframes the gradient of w has little component along the self-motion,
#   ‖N∇w‖ = 4 % of ‖∇w‖ for the UR5e and 0.3 % for the Gen3 pose task (N = I − J†J), against
#   21 % for the Gen3 position task. From t = 0.5 s on, α = 100 has w higher than α = 0 by
#   0.3-0.5 % (UR5e) and by 9-13.5 % (Gen3 position); on the Gen3 pose task the difference stays
#   between −0.8e-4 and +2.0e-4 relative.
name: arms
description: >-
  Menagerie's UR5e (tool: wrist_3_link, position task), Kinova Gen3 (tool: pinch_site,
  position and pose tasks) and Franka Panda (tool: 0.1034 m from the hand, position task,
  fingers frozen) on their own physics (damping, armature, integrator, 2 ms timestep,
  servo force ranges as torque limits), tracking a 5 cm circle through the home keyframe for
  two turns, under five outer loops (eq. (10), damped, strict and soft QP with the joint-position
  limit, mink with its configuration limit), without and with a manipulability secondary task.
experiments:
  ur5e_position:
    config: ../../configs/ur5e_position.yaml
  gen3_position:
    config: ../../configs/gen3_pose.yaml
    set: {experiment: gen3_position, robot.task: position, trajectory.orientation: null}
  gen3_pose:
    config: ../../configs/gen3_pose.yaml
  panda_position:
    config: ../../configs/panda_position.yaml
grid:
  outer.method: [pseudoinverse, damped_pseudoinverse, qp, qp_soft, mink]
  outer.alpha: [0, 100]
overrides:
  - when: {outer.method: [qp, qp_soft, mink]}
    set: {outer.limits: [{type: position}]}
  - when: {outer.method: qp_soft}
    set: {outer.weights: {Wt: 1.0e6}}
# The figures per arm: task error, manipulability, joint angles with their ranges and the arm's
# path (the torque and difference panels of seven-joint arms are the bulk of the committed files;
# the drive table gives the torque ranges).
report:
  figures: [error, cost, joints, strobe]
