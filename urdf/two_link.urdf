<?xml version="1.0"?>
<!--
  The two-link planar arm of the SMRAC paper (Sec. 5.1).

  - Two revolute joints about z; the arm moves in the base's XY plane.
  - l1 = l2 = 0.85 m; m1 = 1.5 kg and m2 = 1 kg are point masses at the far
    end of each link: each inertial sits at the link's tip with a negligible
    rotational inertia (1e-12 kg m^2), which is exactly the model behind the
    paper's M_q(q).
  - This file is the single source of truth for l1, l2, m1 and m2: smrac
    reads them from here (smrac.urdf.load_arm).
  - Visual geometry is primitive only (no meshes).
  - effort = 330 N m (joint 1) and 150 N m (joint 2): the torque limits the plant
    saturates at and the certificate checks (the torque_limit setting overrides them).
    They are the rated torques of a UR10e's shoulder (size-4 joint, 330 N m) and elbow
    (size-3 joint, 150 N m), the nearest arm of this class: 1.3 m of reach against the
    1.7 m here, with a 12.5 kg payload where this arm's tip mass is 1 kg.
-->
<robot name="smrac_two_link">
  <material name="base_grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="link1_blue"><color rgba="0.16 0.42 0.80 1"/></material>
  <material name="link2_orange"><color rgba="0.95 0.55 0.12 1"/></material>
  <material name="joint_dark"><color rgba="0.12 0.12 0.12 1"/></material>
  <material name="tip_red"><color rgba="0.85 0.10 0.15 1"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><box size="0.24 0.24 0.06"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="330" velocity="20"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.85 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/>
    </inertial>
    <visual>
      <origin xyz="0.425 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.035" length="0.85"/></geometry>
      <material name="link1_blue"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.09"/></geometry>
      <material name="joint_dark"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.85 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="150" velocity="20"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.85 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/>
    </inertial>
    <visual>
      <origin xyz="0.425 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.028" length="0.85"/></geometry>
      <material name="link2_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.08"/></geometry>
      <material name="joint_dark"/>
    </visual>
  </link>

  <joint name="ee_joint" type="fixed">
    <parent link="link2"/>
    <child link="ee_link"/>
    <origin xyz="0.85 0 0" rpy="0 0 0"/>
  </joint>

  <link name="ee_link">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="tip_red"/>
    </visual>
  </link>
</robot>
