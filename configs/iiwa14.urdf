<?xml version="1.0"?>
<!-- KUKA LBR iiwa14: kinematic chain written from the DH data in controller.md section 8
     (standard DH, alpha = [-pi/2, pi/2, pi/2, -pi/2, -pi/2, pi/2, 0], a = 0,
     d = [0.36, 0, 0.42, 0, 0.4, 0, 0.126] m). All frames are parallel to the base at the
     zero configuration, so the DH twists appear as joint axes z, y, z, -y, z, y, z.
     Limits are the datasheet values (position and velocity converted to rad and rad/s). 
     Link inertias (mass, centre, inertia about the centre in axes parallel to the base at
     the zero configuration): lbr_fri_ros2_stack, lbr_description/urdf/iiwa14/iiwa14_description.xacro (Apache-2.0; KUKA's CAD via fusion2urdf),
     centres moved from its link frames (at its joint origins) to these (at the DH points).
     Reflected rotor inertias are not published; the physics engine adds its own armature. -->
<robot name="iiwa14">
  <link name="iiwa14_link_0"/>
  <link name="iiwa14_link_1">
    <inertial>
      <origin xyz="0 -0.033795 0.279904" rpy="0 0 0"/>
      <mass value="5.289529"/>
      <inertia ixx="0.042462" ixy="0" ixz="0" iyy="0.042838" iyz="0.006341" izz="0.01587"/>
    </inertial>
  </link>
  <link name="iiwa14_link_2">
    <inertial>
      <origin xyz="0.000136 0.037548 0.076322" rpy="0 0 0"/>
      <mass value="5.688888"/>
      <inertia ixx="0.055182" ixy="-3.3e-05" ixz="5.6e-05" iyy="0.053983" iyz="0.010034" izz="0.016523"/>
    </inertial>
  </link>
  <link name="iiwa14_link_3">
    <inertial>
      <origin xyz="0 0.034913 0.351108" rpy="0 0 0"/>
      <mass value="3.461245"/>
      <inertia ixx="0.02172" ixy="0" ixz="0" iyy="0.02073" iyz="-0.003845" izz="0.007701"/>
    </inertial>
  </link>
  <link name="iiwa14_link_4">
    <inertial>
      <origin xyz="0 -0.029293 0.086944" rpy="0 0 0"/>
      <mass value="4.122995"/>
      <inertia ixx="0.03241" ixy="0" ixz="0" iyy="0.030758" iyz="-0.006022" izz="0.009883"/>
    </inertial>
  </link>
  <link name="iiwa14_link_5">
    <inertial>
      <origin xyz="0 -0.029824 0.283767" rpy="0 0 0"/>
      <mass value="1.563756"/>
      <inertia ixx="0.008677" ixy="0" ixz="0" iyy="0.007297" iyz="0.002869" izz="0.003935"/>
    </inertial>
  </link>
  <link name="iiwa14_link_6">
    <inertial>
      <origin xyz="0 0.00032 0.00495" rpy="0 0 0"/>
      <mass value="2.457878"/>
      <inertia ixx="0.007227" ixy="0" ixz="0" iyy="0.006958" iyz="0.000318" izz="0.004734"/>
    </inertial>
  </link>
  <link name="iiwa14_link_7">
    <inertial>
      <origin xyz="3e-06 -2e-06 0.104782" rpy="0 0 0"/>
      <mass value="0.265331"/>
      <inertia ixx="0.000175" ixy="0" ixz="0" iyy="0.000175" iyz="0" izz="0.000306"/>
    </inertial>
  </link>
  <link name="iiwa14_flange"/>
  <joint name="iiwa14_a1" type="revolute">
    <parent link="iiwa14_link_0"/>
    <child link="iiwa14_link_1"/>
    <origin xyz="0 0 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="1.483530" effort="320.0"/>
  </joint>
  <joint name="iiwa14_a2" type="revolute">
    <parent link="iiwa14_link_1"/>
    <child link="iiwa14_link_2"/>
    <origin xyz="0 0 0.36" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="1.483530" effort="320.0"/>
  </joint>
  <joint name="iiwa14_a3" type="revolute">
    <parent link="iiwa14_link_2"/>
    <child link="iiwa14_link_3"/>
    <origin xyz="0 0 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="1.745329" effort="176.0"/>
  </joint>
  <joint name="iiwa14_a4" type="revolute">
    <parent link="iiwa14_link_3"/>
    <child link="iiwa14_link_4"/>
    <origin xyz="0 0 0.42" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="1.308997" effort="176.0"/>
  </joint>
  <joint name="iiwa14_a5" type="revolute">
    <parent link="iiwa14_link_4"/>
    <child link="iiwa14_link_5"/>
    <origin xyz="0 0 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="2.268928" effort="110.0"/>
  </joint>
  <joint name="iiwa14_a6" type="revolute">
    <parent link="iiwa14_link_5"/>
    <child link="iiwa14_link_6"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="2.356194" effort="40.0"/>
  </joint>
  <joint name="iiwa14_a7" type="revolute">
    <parent link="iiwa14_link_6"/>
    <child link="iiwa14_link_7"/>
    <origin xyz="0 0 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.054326" upper="3.054326" velocity="2.356194" effort="40.0"/>
  </joint>
  <!-- media flange, d7 beyond joint 7 -->
  <joint name="iiwa14_flange_joint" type="fixed">
    <parent link="iiwa14_link_7"/>
    <child link="iiwa14_flange"/>
    <origin xyz="0 0 0.126" rpy="0 0 0"/>
  </joint>
</robot>
