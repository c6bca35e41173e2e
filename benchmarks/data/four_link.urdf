<?xml version="1.0"?>
<!-- Written by benchmarks/data/four_link_urdf.py (its docstring says what the arm is). -->
<robot name="smrac_four_link">
  <link name="base_link"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05" upper="3.05" effort="150" velocity="2.094"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.309375 0 0" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.003950" ixy="0" ixz="0" iyy="0.092598" iyz="0" izz="0.092523"/>
    </inertial>
    <visual>
      <origin xyz="0.225 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.45"/></geometry>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.45 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05" upper="3.05" effort="90" velocity="3.142"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.271429 0 0" rpy="0 0 0"/>
      <mass value="2.8"/>
      <inertia ixx="0.002142" ixy="0" ixz="0" iyy="0.051305" iyz="0" izz="0.051278"/>
    </inertial>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.035" length="0.4"/></geometry>
    </visual>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05" upper="3.05" effort="40" velocity="3.142"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.233333 0 0" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.000969" ixy="0" ixz="0" iyy="0.025199" iyz="0" izz="0.025137"/>
    </inertial>
    <visual>
      <origin xyz="0.175 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.35"/></geometry>
    </visual>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05" upper="3.05" effort="12" velocity="3.142"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0.156250 0 0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.000264" ixy="0" ixz="0" iyy="0.005639" iyz="0" izz="0.005685"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.025" length="0.25"/></geometry>
    </visual>
  </link>
  <joint name="ee_joint" type="fixed">
    <parent link="link4"/>
    <child link="ee_link"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
  </joint>
  <link name="ee_link"/>
</robot>
