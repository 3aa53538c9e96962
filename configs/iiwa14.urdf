<?xml version="1.0"?>
<!-- KUKA LBR iiwa14: kinematic chain written from the DH data in controller.md section 8
     (standard DH, alpha = [-pi/2, pi/2, pi/2, -pi/2, -pi/2, pi/2, 0], a = 0,
     d = [0.36, 0, 0.42, 0, 0.4, 0, 0.126] m). All frames are parallel to the base at the
     zero configuration, so the DH twists appear as joint axes z, y, z, -y, z, y, z.
     Limits are the datasheet values (position and velocity converted to rad and rad/s). -->
<robot name="iiwa14">
  <link name="iiwa14_link_0"/>
  <link name="iiwa14_link_1"/>
  <link name="iiwa14_link_2"/>
  <link name="iiwa14_link_3"/>
  <link name="iiwa14_link_4"/>
  <link name="iiwa14_link_5"/>
  <link name="iiwa14_link_6"/>
  <link name="iiwa14_link_7"/>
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
