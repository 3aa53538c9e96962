<?xml version="1.0"?>
<!-- planar4: the paper's 4-DOF planar arm (controller.md section 8): four revolute joints
     about z, four links of 0.1 m along x at the zero configuration, base at the origin.
     Limits as in the paper: +-2 rad, +-2 rad/s, +-10 N m. 
     Inertias (for the physics engine) are plausible ones, not the paper's (it gives none):
     0.5 kg per link, centred on it, a thin rod's m l^2/12 about y and z. -->
<robot name="planar4">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="0.000417" iyz="0" izz="0.000417"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="0.000417" iyz="0" izz="0.000417"/>
    </inertial>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="0.000417" iyz="0" izz="0.000417"/>
    </inertial>
  </link>
  <link name="link4">
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="0.000417" iyz="0" izz="0.000417"/>
    </inertial>
  </link>
  <link name="tip"/>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.000000" upper="2.000000" velocity="2.000000" effort="10.0"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.000000" upper="2.000000" velocity="2.000000" effort="10.0"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.000000" upper="2.000000" velocity="2.000000" effort="10.0"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.000000" upper="2.000000" velocity="2.000000" effort="10.0"/>
  </joint>
  <!-- tool point at the end of the fourth link -->
  <joint name="tip_joint" type="fixed">
    <parent link="link4"/>
    <child link="tip"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
  </joint>
</robot>
