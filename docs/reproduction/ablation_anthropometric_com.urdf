<?xml version="1.0"?>
<!--
  SURENA III, planar (sagittal) 7-link 6-DOF model of Sadedel et al.

  Frames follow REP 103: x forward, y left, z up; every joint turns about +y
  (a positive pitch lowers the toe).  Each link frame sits at the joint that
  carries the link; in the zero pose every link hangs straight down.

  From the paper: lengths (Table 1), masses and centroidal inertias (Table 2).
  ASSUMED, because the paper gives no centre-of-mass positions:
    - trunk CoM L_tr/2 above the hip joint;
    - thigh and shank CoM at mid-length;
    - foot CoM at the middle of the sole length ((L_af - L_ab)/2 ahead of the
      ankle) and half the ankle height below the ankle.
  Only I_yy matters in the plane; I_xx and I_zz are set equal to it so the
  inertia stays physically valid for 3D tools.
  Joint limits are ASSUMED, because the paper gives none.  They are what a
  SURENA III-class leg (brushless DC motors of ~200 W through harmonic drives
  of ~100:1, position-controlled) plausibly allows, and what human walking
  uses with room to spare:
    - hip pitch  -110 .. +30 deg (-1.92 .. 0.52 rad): human hip flexion reaches
      ~120 deg and extension ~20-30 deg; a negative hip pitch swings the thigh
      forward.
    - knee pitch    0 .. 143 deg (0 .. 2.5 rad): a knee bends one way only; the
      planner's 5 deg singularity rule is a separate, stricter check.
    - ankle pitch -65 .. +45 deg (-1.134 .. 0.785 rad): a negative ankle pitch
      raises the toe.  Wider than a human ankle (about -20 .. +50 deg) because a
      humanoid's crouched walk (knee 27-83 deg in Table 3's gait) asks its ankle
      for a deep toe-up angle: Table 3's gait reaches -58.6 deg.
    - velocity 10 rad/s: a motor at ~9500 rpm through a 100:1 drive.
    - effort 150 N m: short-time peak torque of such a drive (the largest
      torque of the paper's Table 3 gait at 1 km/h is ~63 N m).
  heeltoe_planner.robot_model reads these limits and the realisability check
  (heeltoe_optimizer.realisability) refuses motions that leave them.
  The fixed frame trunk_top marks the top of the trunk (L_tr).
  The fixed frames *_sole, *_toe and *_heel mark the sole point below the
  ankle and the toe and heel edges; the planner and dynamics read the foot
  geometry from them.
-->
<robot name="surena3_planar">
  <link name="trunk">
    <inertial>
      <origin xyz="0 0 0.315" rpy="0 0 0"/>
      <mass value="20.15"/>
      <inertia ixx="0.251" ixy="0" ixz="0" iyy="0.251" iyz="0" izz="0.251"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.315" rpy="0 0 0"/>
      <geometry><box size="0.12 0.30 0.63"/></geometry>
    </visual>
  </link>
  <joint name="trunk_top_joint" type="fixed">
    <parent link="trunk"/>
    <child link="trunk_top"/>
    <origin xyz="0 0 0.63" rpy="0 0 0"/>
  </joint>
  <link name="trunk_top"/>

  <!-- right leg -->
  <joint name="right_hip_pitch" type="revolute">
    <parent link="trunk"/>
    <child link="right_thigh"/>
    <origin xyz="0 -0.1 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.92" upper="0.52" effort="150" velocity="10"/>
  </joint>
  <link name="right_thigh">
    <inertial>
      <origin xyz="0 0 -0.15588" rpy="0 0 0"/>
      <mass value="4.43"/>
      <inertia ixx="0.054" ixy="0" ixz="0" iyy="0.054" iyz="0" izz="0.054"/>
    </inertial>
  </link>
  <joint name="right_knee_pitch" type="revolute">
    <parent link="right_thigh"/>
    <child link="right_shank"/>
    <origin xyz="0 0 -0.36" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="2.5" effort="150" velocity="10"/>
  </joint>
  <link name="right_shank">
    <inertial>
      <origin xyz="0 0 -0.15588" rpy="0 0 0"/>
      <mass value="3.49"/>
      <inertia ixx="0.063" ixy="0" ixz="0" iyy="0.063" iyz="0" izz="0.063"/>
    </inertial>
  </link>
  <joint name="right_ankle_pitch" type="revolute">
    <parent link="right_shank"/>
    <child link="right_foot"/>
    <origin xyz="0 0 -0.36" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.134" upper="0.785" effort="150" velocity="10"/>
  </joint>
  <link name="right_foot">
    <inertial>
      <origin xyz="-0.032 0 -0.0465" rpy="0 0 0"/>
      <mass value="3.25"/>
      <inertia ixx="0.029" ixy="0" ixz="0" iyy="0.029" iyz="0" izz="0.029"/>
    </inertial>
    <visual>
      <origin xyz="-0.032 0 -0.0465" rpy="0 0 0"/>
      <geometry><box size="0.262 0.14 0.093"/></geometry>
    </visual>
  </link>
  <joint name="right_sole_joint" type="fixed">
    <parent link="right_foot"/>
    <child link="right_sole"/>
    <origin xyz="0 0 -0.093" rpy="0 0 0"/>
  </joint>
  <link name="right_sole"/>
  <joint name="right_toe_joint" type="fixed">
    <parent link="right_foot"/>
    <child link="right_toe"/>
    <origin xyz="0.099 0 -0.093" rpy="0 0 0"/>
  </joint>
  <link name="right_toe"/>
  <joint name="right_heel_joint" type="fixed">
    <parent link="right_foot"/>
    <child link="right_heel"/>
    <origin xyz="-0.163 0 -0.093" rpy="0 0 0"/>
  </joint>
  <link name="right_heel"/>

  <!-- left leg: the same as the right one, 0.2 m to its left -->
  <joint name="left_hip_pitch" type="revolute">
    <parent link="trunk"/>
    <child link="left_thigh"/>
    <origin xyz="0 0.1 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.92" upper="0.52" effort="150" velocity="10"/>
  </joint>
  <link name="left_thigh">
    <inertial>
      <origin xyz="0 0 -0.15588" rpy="0 0 0"/>
      <mass value="4.43"/>
      <inertia ixx="0.054" ixy="0" ixz="0" iyy="0.054" iyz="0" izz="0.054"/>
    </inertial>
  </link>
  <joint name="left_knee_pitch" type="revolute">
    <parent link="left_thigh"/>
    <child link="left_shank"/>
    <origin xyz="0 0 -0.36" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="2.5" effort="150" velocity="10"/>
  </joint>
  <link name="left_shank">
    <inertial>
      <origin xyz="0 0 -0.15588" rpy="0 0 0"/>
      <mass value="3.49"/>
      <inertia ixx="0.063" ixy="0" ixz="0" iyy="0.063" iyz="0" izz="0.063"/>
    </inertial>
  </link>
  <joint name="left_ankle_pitch" type="revolute">
    <parent link="left_shank"/>
    <child link="left_foot"/>
    <origin xyz="0 0 -0.36" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.134" upper="0.785" effort="150" velocity="10"/>
  </joint>
  <link name="left_foot">
    <inertial>
      <origin xyz="-0.032 0 -0.0465" rpy="0 0 0"/>
      <mass value="3.25"/>
      <inertia ixx="0.029" ixy="0" ixz="0" iyy="0.029" iyz="0" izz="0.029"/>
    </inertial>
    <visual>
      <origin xyz="-0.032 0 -0.0465" rpy="0 0 0"/>
      <geometry><box size="0.262 0.14 0.093"/></geometry>
    </visual>
  </link>
  <joint name="left_sole_joint" type="fixed">
    <parent link="left_foot"/>
    <child link="left_sole"/>
    <origin xyz="0 0 -0.093" rpy="0 0 0"/>
  </joint>
  <link name="left_sole"/>
  <joint name="left_toe_joint" type="fixed">
    <parent link="left_foot"/>
    <child link="left_toe"/>
    <origin xyz="0.099 0 -0.093" rpy="0 0 0"/>
  </joint>
  <link name="left_toe"/>
  <joint name="left_heel_joint" type="fixed">
    <parent link="left_foot"/>
    <child link="left_heel"/>
    <origin xyz="-0.163 0 -0.093" rpy="0 0 0"/>
  </joint>
  <link name="left_heel"/>
</robot>
