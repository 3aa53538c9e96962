<?xml version="1.0"?>
<!-- KUKA LBR iiwa7: kinematic chain written from the DH data in controller.md section 8
     (standard DH, alpha = [-pi/2, pi/2, pi/2, -pi/2, -pi/2, pi/2, 0], a = 0,
     d = [0.34, 0, 0.4, 0, 0.4, 0, 0.126] m). All frames are parallel to the base at the
     zero configuration, so the DH twists appear as joint axes z, y, z, -y, z, y, z.
     Limits are the datasheet values (position and velocity converted to rad and rad/s). 
     Link inertias (mass, centre, inertia about the centre in axes parallel to the base at
     the zero configuration): lbr_fri_ros2_stack, lbr_description/urdf/iiwa7/iiwa7_description.xacro (Apache-2.0; KUKA's CAD via fusion2urdf),
     centres moved from its link frames (at its joint origins) to these (at the DH points).
     Reflected rotor inertias are not published; the physics engine adds its own armature. -->
<robot name="iiwa7">
  <link name="iiwa7_link_0"/>
  <link name="iiwa7_link_1">
    <inertial>
      <origin xyz="0 -0.034819 0.270799" rpy="0 0 0"/>
      <mass value="3.394011"/>
      <inertia ixx="0.021383" ixy="0" ixz="0" iyy="0.020403" iyz="0.003797" izz="0.007563"/>
    </inertial>
  </link>
  <link name="iiwa7_link_2">
    <inertial>
      <origin xyz="0 0.029293 0.086944" rpy="0 0 0"/>
      <mass value="4.031991"/>
      <inertia ixx="0.031697" ixy="0" ixz="0" iyy="0.03008" iyz="0.005889" izz="0.009666"/>
    </inertial>
  </link>
  <link name="iiwa7_link_3">
    <inertial>
      <origin xyz="0 0.034819 0.330799" rpy="0 0 0"/>
      <mass value="3.394011"/>
      <inertia ixx="0.021383" ixy="0" ixz="0" iyy="0.020403" iyz="-0.003797" izz="0.007563"/>
    </inertial>
  </link>
  <link name="iiwa7_link_4">
    <inertial>
      <origin xyz="0 -0.029293 0.086944" rpy="0 0 0"/>
      <mass value="4.031989"/>
      <inertia ixx="0.031695" ixy="0" ixz="0" iyy="0.030079" iyz="-0.005889" izz="0.009665"/>
    </inertial>
  </link>
  <link name="iiwa7_link_5">
    <inertial>
      <origin xyz="0 -0.029824 0.283767" rpy="0 0 0"/>
      <mass value="1.529239"/>
      <inertia ixx="0.008485" ixy="0" ixz="0" iyy="0.007136" iyz="0.002806" izz="0.003848"/>
    </inertial>
  </link>
  <link name="iiwa7_link_6">
    <inertial>
      <origin xyz="0 0.00032 0.00495" rpy="0 0 0"/>
      <mass value="2.403626"/>
      <inertia ixx="0.007067" ixy="0" ixz="0" iyy="0.006804" iyz="0.000311" izz="0.004629"/>
    </inertial>
  </link>
  <link name="iiwa7_link_7">
    <inertial>
      <origin xyz="3e-06 -2e-06 0.104782" rpy="0 0 0"/>
      <mass value="0.259474"/>
      <inertia ixx="0.000171" ixy="0" ixz="0" iyy="0.000171" iyz="0" izz="0.000299"/>
    </inertial>
  </link>
  <link name="iiwa7_flange"/>
  <link name="iiwa7_tool"/>
  <joint name="iiwa7_a1" type="revolute">
    <parent link="iiwa7_link_0"/>
    <child link="iiwa7_link_1"/>
    <origin xyz="0 0 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="1.710423" effort="176.0"/>
  </joint>
  <joint name="iiwa7_a2" type="revolute">
    <parent link="iiwa7_link_1"/>
    <child link="iiwa7_link_2"/>
    <origin xyz="0 0 0.34" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="1.710423" effort="176.0"/>
  </joint>
  <joint name="iiwa7_a3" type="revolute">
    <parent link="iiwa7_link_2"/>
    <child link="iiwa7_link_3"/>
    <origin xyz="0 0 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="1.745329" effort="110.0"/>
  </joint>
  <joint name="iiwa7_a4" type="revolute">
    <parent link="iiwa7_link_3"/>
    <child link="iiwa7_link_4"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="2.268928" effort="110.0"/>
  </joint>
  <joint name="iiwa7_a5" type="revolute">
    <parent link="iiwa7_link_4"/>
    <child link="iiwa7_link_5"/>
    <origin xyz="0 0 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="2.443461" effort="110.0"/>
  </joint>
  <joint name="iiwa7_a6" type="revolute">
    <parent link="iiwa7_link_5"/>
    <child link="iiwa7_link_6"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="3.141593" effort="40.0"/>
  </joint>
  <joint name="iiwa7_a7" type="revolute">
    <parent link="iiwa7_link_6"/>
    <child link="iiwa7_link_7"/>
    <origin xyz="0 0 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.054326" upper="3.054326" velocity="3.141593" effort="40.0"/>
  </joint>
  <!-- media flange, d7 beyond joint 7 -->
  <joint name="iiwa7_flange_joint" type="fixed">
    <parent link="iiwa7_link_7"/>
    <child link="iiwa7_flange"/>
    <origin xyz="0 0 0.126" rpy="0 0 0"/>
  </joint>
  <!-- the experiment's tool: TCP 0.195 m along the flange z axis -->
  <joint name="iiwa7_tool_joint" type="fixed">
    <parent link="iiwa7_flange"/>
    <child link="iiwa7_tool"/>
    <origin xyz="0 0 0.195" rpy="0 0 0"/>
  </joint>
</robot>
