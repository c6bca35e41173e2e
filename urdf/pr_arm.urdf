<?xml version="1.0"?>
<!--
  A planar prismatic-revolute arm: a carriage on a linear axis along the base's x, and one link that turns
  about z on it (a gantry with a turning arm, the third kind of joint layout smrac runs beside the paper's
  revolute-revolute arm and the redundant three-link).

  - Joint 1, "slide": prismatic along x, travel ±0.4 m, effort 150 N, velocity 1 m/s: a belt-driven
    linear axis of this size.
  - Joint 2, "elbow": revolute about z on the carriage, ±π, effort 60 N m, velocity 3.142 rad/s.
  - The carriage: 3.0 kg, a 0.20 × 0.15 × 0.10 m block about its centre. The link: l = 0.6 m, 1.5 kg, a
    tube of radius 40 mm along its x axis, its centre of mass at 0.3 m.
  - Kinematics: x = s + l cos q2, y = l sin q2; J = [[1, −l sin q2], [0, l cos q2]], det J = l cos q2:
    singular when the link points along ±y (|y| = l), and nowhere else.
  - Visual geometry is primitive only (no meshes).
-->
<robot name="smrac_pr_arm">
  <material name="base_grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="carriage_blue"><color rgba="0.16 0.42 0.80 1"/></material>
  <material name="link_orange"><color rgba="0.95 0.55 0.12 1"/></material>
  <material name="tip_red"><color rgba="0.85 0.10 0.15 1"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.08" rpy="0 0 0"/>
      <geometry><box size="1.0 0.08 0.04"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <joint name="slide" type="prismatic">
    <parent link="base_link"/>
    <child link="carriage"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.4" upper="0.4" effort="150" velocity="1.0"/>
  </joint>

  <link name="carriage">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.008125" ixy="0" ixz="0" iyy="0.0125" iyz="0" izz="0.015625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><box size="0.2 0.15 0.1"/></geometry>
      <material name="carriage_blue"/>
    </visual>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="carriage"/>
    <child link="link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="60" velocity="3.142"/>
  </joint>

  <link name="link">
    <inertial>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.0012" ixy="0" ixz="0" iyy="0.0456" iyz="0" izz="0.0456"/>
    </inertial>
    <visual>
      <origin xyz="0.3 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.6"/></geometry>
      <material name="link_orange"/>
    </visual>
  </link>

  <joint name="tip" type="fixed">
    <parent link="link"/>
    <child link="ee_link"/>
    <origin xyz="0.6 0 0" rpy="0 0 0"/>
  </joint>

  <link name="ee_link">
    <visual>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="tip_red"/>
    </visual>
  </link>
</robot>
