<?xml version="1.0"?>
<!--
  A test arm written to exercise every path of smrac.robot.chain and its kernels (made by hand for
  tests/test_robot_dynamics.py; no physical meaning): distributed inertias with off-diagonal terms and
  rotated <inertial> origins, joint origins with rpy, a fixed joint in the middle of the chain carrying
  mass, a prismatic joint, non-unit, non-principal axes, a continuous joint, a massive link fixed to the
  base (ignored), an off-path link fixed to link 1 (lumped into it), and an end-effector link that
  carries mass itself (lumped into link 4).
-->
<robot name="twisted_chain">
  <link name="base_link">
    <inertial><mass value="3.0"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
  </link>
  <joint name="pedestal_joint" type="fixed">
    <parent link="base_link"/><child link="pedestal"/>
    <origin xyz="0 0 0.1" rpy="0 0 0.3"/>
  </joint>
  <link name="pedestal">
    <inertial><mass value="5.0"/><inertia ixx="0.2" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.2"/></inertial>
  </link>

  <joint name="j1" type="revolute">
    <parent link="pedestal"/><child link="link1"/>
    <origin xyz="0.05 -0.02 0.25" rpy="0.1 -0.2 0.3"/>
    <axis xyz="0 0 2"/>
    <limit lower="-3" upper="3" effort="120" velocity="3"/>
    <dynamics damping="0.5" friction="0.1"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.02 0.01 0.15" rpy="0.3 0.2 -0.4"/>
      <mass value="3.2"/>
      <inertia ixx="0.031" ixy="0.002" ixz="-0.003" iyy="0.027" iyz="0.0015" izz="0.011"/>
    </inertial>
  </link>
  <joint name="sensor_joint" type="fixed">
    <parent link="link1"/><child link="sensor"/>
    <origin xyz="0.08 0.05 0.1" rpy="0.5 0 1.0"/>
  </joint>
  <link name="sensor">
    <inertial>
      <origin xyz="0.01 0 0.02" rpy="0 0.4 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.0008" ixy="0.0001" ixz="0" iyy="0.0006" iyz="-0.00005" izz="0.0005"/>
    </inertial>
  </link>

  <joint name="j2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.0 0.03 0.3" rpy="-0.6 0.25 0.1"/>
    <axis xyz="1 2 0.5"/>
    <limit lower="-2" upper="2.5" effort="80" velocity="3"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.18 -0.02 0.03" rpy="-0.2 0.1 0.7"/>
      <mass value="2.1"/>
      <inertia ixx="0.006" ixy="-0.0012" ixz="0.0009" iyy="0.024" iyz="0.0004" izz="0.022"/>
    </inertial>
  </link>
  <joint name="bracket_joint" type="fixed">
    <parent link="link2"/><child link="bracket"/>
    <origin xyz="0.35 0.01 -0.02" rpy="0.2 -0.5 0.35"/>
  </joint>
  <link name="bracket">
    <inertial>
      <origin xyz="0.03 0.02 -0.01" rpy="0.7 0 -0.3"/>
      <mass value="0.9"/>
      <inertia ixx="0.0021" ixy="0.0003" ixz="-0.0002" iyy="0.0017" iyz="0.0001" izz="0.0012"/>
    </inertial>
  </link>

  <joint name="j3" type="prismatic">
    <parent link="bracket"/><child link="link3"/>
    <origin xyz="0.06 0 0.02" rpy="0 0.3 -0.2"/>
    <axis xyz="0.3 -1 0.2"/>
    <limit lower="-0.1" upper="0.2" effort="300" velocity="0.5"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.0 0.1 0.04" rpy="0.1 0.2 0.3"/>
      <mass value="1.4"/>
      <inertia ixx="0.009" ixy="0.0007" ixz="0.0011" iyy="0.004" iyz="-0.0006" izz="0.0085"/>
    </inertial>
  </link>

  <joint name="j4" type="continuous">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0.02 0.2 -0.03" rpy="1.1 -0.4 0.6"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0.0 0.08 0.01" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.0016" ixy="-0.0002" ixz="0.0001" iyy="0.0009" iyz="0.0003" izz="0.0014"/>
    </inertial>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link4"/><child link="tool"/>
    <origin xyz="0.01 0.15 0.02" rpy="0.3 0.2 -0.1"/>
  </joint>
  <link name="tool">
    <inertial>
      <origin xyz="0 0.02 0" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0002"/>
    </inertial>
  </link>
</robot>
