<!--
  arm7: a generic 7-dof anthropomorphic arm designed for redqp (not modelled on any product).

  Kinematics, at q = 0 the arm points straight up (+z): joint axes alternate z / y / z / y / z / y / z
  (shoulder yaw, shoulder pitch, upper-arm roll, elbow, forearm roll, wrist pitch, flange roll).
  Shoulder 0.30 m above the base, upper arm 0.38 m, forearm 0.35 m, wrist to flange 0.12 m:
  reach 0.85 m from the shoulder, flange 1.15 m above the base when stretched.
  Angles are in radians (MuJoCo converts no degrees in the range of an unlimited joint).
  Links are solid-cylinder estimates (mass [kg], centre of mass on the link axis, inertia about it
  [kg m^2]); their ranges are carried as jnt_range but not enforced (limited="false"): redqp
  measures violations. Torque motors of gear 1; contacts disabled; geoms are visual only (no mass:
  inertiafromgeom is false): each link a capsule of its own colour, each joint axis a dark cylinder
  along the axis, so that a rendered video tells them apart.
-->
<mujoco model="arm7">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.001" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <default>
    <joint type="hinge" limited="false" damping="0" armature="0" frictionloss="0"/>
    <geom type="capsule" contype="0" conaffinity="0" rgba="0.75 0.75 0.8 1"/>
    <motor gear="1" ctrllimited="true"/>
    <default class="axis">
      <geom type="cylinder" group="2" rgba="0.25 0.25 0.28 1"/>
    </default>
  </default>
  <worldbody>
    <geom name="base" type="cylinder" size="0.08 0.05" pos="0 0 0.05" rgba="0.3 0.3 0.3 1"/>
    <body name="shoulder_yaw_link" pos="0 0 0.10">
      <joint name="q1" axis="0 0 1" range="-2.8798 2.8798"/>  <!-- ±165° -->
      <geom class="axis" fromto="0 0 -0.015 0 0 0.015" size="0.0784"/>
      <inertial pos="0 0 0.10" mass="4.0" diaginertia="0.01823 0.01823 0.0098"/>
      <geom fromto="0 0 0 0 0 0.20" size="0.07" rgba="0.0 0.45 0.7 1"/>
      <body name="shoulder_pitch_link" pos="0 0 0.20">
        <joint name="q2" axis="0 1 0" range="-2.0071 2.0071"/>  <!-- ±115° -->
        <geom class="axis" fromto="0 -0.078 0 0 0.078 0" size="0.0663"/>
        <inertial pos="0 0 0.09" mass="3.5" diaginertia="0.01423 0.01423 0.00739"/>
        <geom fromto="0 0 0 0 0 0.19" size="0.065" rgba="0.9 0.6 0.0 1"/>
        <body name="upper_arm_link" pos="0 0 0.19">
          <joint name="q3" axis="0 0 1" range="-2.8798 2.8798"/>  <!-- ±165° -->
          <geom class="axis" fromto="0 0 -0.015 0 0 0.015" size="0.0672"/>
          <inertial pos="0 0 0.10" mass="3.0" diaginertia="0.01172 0.01172 0.0054"/>
          <geom fromto="0 0 0 0 0 0.19" size="0.06" rgba="0.0 0.62 0.45 1"/>
          <body name="elbow_link" pos="0 0 0.19">
            <joint name="q4" axis="0 1 0" range="-2.1817 2.1817"/>  <!-- ±125° -->
            <geom class="axis" fromto="0 -0.066 0 0 0.066 0" size="0.0561"/>
            <inertial pos="0 0 0.09" mass="2.5" diaginertia="0.00864 0.00864 0.00378"/>
            <geom fromto="0 0 0 0 0 0.18" size="0.055" rgba="0.84 0.37 0.0 1"/>
            <body name="forearm_link" pos="0 0 0.18">
              <joint name="q5" axis="0 0 1" range="-2.8798 2.8798"/>  <!-- ±165° -->
              <geom class="axis" fromto="0 0 -0.015 0 0 0.015" size="0.056"/>
              <inertial pos="0 0 0.08" mass="2.0" diaginertia="0.00607 0.00607 0.0025"/>
              <geom fromto="0 0 0 0 0 0.17" size="0.05" rgba="0.8 0.47 0.65 1"/>
              <body name="wrist_pitch_link" pos="0 0 0.17">
                <joint name="q6" axis="0 1 0" range="-2.0071 2.0071"/>  <!-- ±115° -->
                <geom class="axis" fromto="0 -0.054 0 0 0.054 0" size="0.0459"/>
                <inertial pos="0 0 0.03" mass="1.5" diaginertia="0.00121 0.00121 0.00152"/>
                <geom fromto="0 0 0 0 0 0.06" size="0.045" rgba="0.34 0.71 0.91 1"/>
                <body name="flange_link" pos="0 0 0.06">
                  <joint name="q7" axis="0 0 1" range="-2.9671 2.9671"/>  <!-- ±170° -->
                  <geom class="axis" fromto="0 0 -0.015 0 0 0.015" size="0.0448"/>
                  <inertial pos="0 0 0.03" mass="1.0" diaginertia="0.0007 0.0007 0.0008"/>
                  <geom type="cylinder" size="0.04 0.03" pos="0 0 0.03" rgba="0.94 0.89 0.26 1"/>
                  <site name="ee" pos="0 0 0.06" size="0.01"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="m1" joint="q1" ctrlrange="-87 87"/>
    <motor name="m2" joint="q2" ctrlrange="-87 87"/>
    <motor name="m3" joint="q3" ctrlrange="-87 87"/>
    <motor name="m4" joint="q4" ctrlrange="-50 50"/>
    <motor name="m5" joint="q5" ctrlrange="-12 12"/>
    <motor name="m6" joint="q6" ctrlrange="-12 12"/>
    <motor name="m7" joint="q7" ctrlrange="-12 12"/>
  </actuator>
</mujoco>
