<?xml version="1.0"?>
<!--
  A planar, redundant three-link arm: the two-link arm's reach with one joint more.

  - Three revolute joints about z; the arm moves in the base's XY plane (three joints
    for a 2-D task: one degree of redundancy).
  - l1 = l2 = 0.6 m, l3 = 0.5 m: 1.7 m of reach, the two-link arm's l1 + l2.
  - Distributed inertias: each link is a solid aluminium-like tube along its x axis
    (link 1: 2.0 kg, r = 45 mm; link 2: 1.6 kg, r = 40 mm; link 3: 1.0 kg, r = 35 mm)
    carrying the next joint's motor at its far end as a cylinder about z (2.0 kg,
    r = 55 mm, h = 100 mm at joint 2; 1.2 kg, r = 45 mm, h = 90 mm at joint 3) or, on
    link 3, a tool flange (0.3 kg, r = 40 mm, h = 30 mm). Each <inertial> is that
    composite, lumped by the parallel-axis theorem about its centre of mass:
    4.0 kg at 0.45 m, 2.8 kg at 0.4286 m, 1.3 kg at 0.3077 m.
  - effort = 330, 150 and 56 N m; velocity = 2.094, 3.142 and 3.142 rad/s: the rated
    torques and speeds of a UR10e's shoulder (size-4 joint), elbow (size-3) and wrist
    (size-2), the nearest arm of this class (1.3 m of reach, 33.5 kg). Holding this arm
    outstretched in a vertical plane takes 65 N m at joint 1.
  - Visual geometry is primitive only (no meshes).
-->
<robot name="smrac_three_link">
  <material name="base_grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="link1_blue"><color rgba="0.16 0.42 0.80 1"/></material>
  <material name="link2_orange"><color rgba="0.95 0.55 0.12 1"/></material>
  <material name="link3_green"><color rgba="0.20 0.65 0.35 1"/></material>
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
    <limit lower="-6.2832" upper="6.2832" effort="330" velocity="2.094"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.45 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.005204" ixy="0" ixz="0" iyy="0.154192" iyz="0" izz="0.154038"/>
    </inertial>
    <visual>
      <origin xyz="0.3 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.6"/></geometry>
      <material name="link1_blue"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.11"/></geometry>
      <material name="joint_dark"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.6 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="150" velocity="3.142"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.428571 0 0" rpy="0 0 0"/>
      <mass value="2.8"/>
      <inertia ixx="0.002698" ixy="0" ixz="0" iyy="0.111772" iyz="0" izz="0.111569"/>
    </inertial>
    <visual>
      <origin xyz="0.3 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.6"/></geometry>
      <material name="link2_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.10"/></geometry>
      <material name="joint_dark"/>
    </visual>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.6 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="56" velocity="3.142"/>
  </joint>

  <link name="link3">
    <inertial>
      <origin xyz="0.307692 0 0" rpy="0 0 0"/>
      <mass value="1.3"/>
      <inertia ixx="0.000755" ixy="0" ixz="0" iyy="0.035705" iyz="0" izz="0.035803"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.035" length="0.5"/></geometry>
      <material name="link3_green"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.09"/></geometry>
      <material name="joint_dark"/>
    </visual>
  </link>

  <joint name="ee_joint" type="fixed">
    <parent link="link3"/>
    <child link="ee_link"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
  </joint>

  <link name="ee_link">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
      <material name="tip_red"/>
    </visual>
  </link>
</robot>
