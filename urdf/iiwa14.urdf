<?xml version="1.0"?>
<!--
  KUKA LBR iiwa 14 R820, written from its published kinematic parameters (DH: d1 = 0.36,
  d3 = 0.42, d5 = 0.40, d7 = 0.126 m; alternating ±90° twists) in the joint-frame layout of
  the ROS iiwa_description package (frames rotated so that every axis is its local z).
  Position limits ±170°, ±120°, ±170°, ±120°, ±170°, ±120°, ±175°; speed limits of the
  iiwa 14 (85, 85, 100, 75, 130, 135, 135 °/s). Collision shapes are simple cylinders and
  spheres of plausible size, not the vendor meshes.
-->
<robot name="iiwa14">
  <material name="orange"><color rgba="1 0.42 0.04 1"/></material>
  <material name="grey"><color rgba="0.4 0.4 0.4 1"/></material>
  <link name="iiwa_link_0">
    <visual><origin xyz="0 0 0.07875"/><geometry><cylinder radius="0.1" length="0.1575"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.07875"/><geometry><cylinder radius="0.1" length="0.1575"/></geometry></collision>
  </link>
  <joint name="iiwa_joint_1" type="revolute">
    <parent link="iiwa_link_0"/><child link="iiwa_link_1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" effort="300" velocity="1.4835298642"/>
  </joint>
  <link name="iiwa_link_1">
    <visual><origin xyz="0.0 0.0 0.10125" rpy="0 0 0"/><geometry><cylinder radius="0.09" length="0.2025"/></geometry><material name="orange"/></visual>
    <visual><geometry><sphere radius="0.09"/></geometry><material name="orange"/></visual>
    <collision><origin xyz="0.0 0.0 0.10125" rpy="0 0 0"/><geometry><cylinder radius="0.09" length="0.2025"/></geometry></collision>
    <collision><geometry><sphere radius="0.09"/></geometry></collision>
  </link>
  <joint name="iiwa_joint_2" type="revolute">
    <parent link="iiwa_link_1"/><child link="iiwa_link_2"/>
    <origin xyz="0 0 0.2025" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951024" upper="2.0943951024" effort="300" velocity="1.4835298642"/>
  </joint>
  <link name="iiwa_link_2">
    <visual><origin xyz="0.0 0.10225 0.0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.08" length="0.2045"/></geometry><material name="grey"/></visual>
    <visual><geometry><sphere radius="0.08"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0.0 0.10225 0.0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.08" length="0.2045"/></geometry></collision>
    <collision><geometry><sphere radius="0.08"/></geometry></collision>
  </link>
  <joint name="iiwa_joint_3" type="revolute">
    <parent link="iiwa_link_2"/><child link="iiwa_link_3"/>
    <origin xyz="0 0.2045 0" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" effort="300" velocity="1.7453292520"/>
  </joint>
  <link name="iiwa_link_3">
    <visual><origin xyz="0.0 0.0 0.10775" rpy="0 0 0"/><geometry><cylinder radius="0.08" length="0.2155"/></geometry><material name="orange"/></visual>
    <visual><geometry><sphere radius="0.08"/></geometry><material name="orange"/></visual>
    <collision><origin xyz="0.0 0.0 0.10775" rpy="0 0 0"/><geometry><cylinder radius="0.08" length="0.2155"/></geometry></collision>
    <collision><geometry><sphere radius="0.08"/></geometry></collision>
  </link>
  <joint name="iiwa_joint_4" type="revolute">
    <parent link="iiwa_link_3"/><child link="iiwa_link_4"/>
    <origin xyz="0 0 0.2155" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951024" upper="2.0943951024" effort="300" velocity="1.3089969390"/>
  </joint>
  <link name="iiwa_link_4">
    <visual><origin xyz="0.0 0.09225 0.0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.075" length="0.1845"/></geometry><material name="grey"/></visual>
    <visual><geometry><sphere radius="0.075"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0.0 0.09225 0.0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.075" length="0.1845"/></geometry></collision>
    <collision><geometry><sphere radius="0.075"/></geometry></collision>
  </link>
  <joint name="iiwa_joint_5" type="revolute">
    <parent link="iiwa_link_4"/><child link="iiwa_link_5"/>
    <origin xyz="0 0.1845 0" rpy="-1.5707963267948966 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" effort="300" velocity="2.2689280276"/>
  </joint>
  <link name="iiwa_link_5">
    <visual><origin xyz="0.0 0.0 0.10775" rpy="0 0 0"/><geometry><cylinder radius="0.07" length="0.2155"/></geometry><material name="orange"/></visual>
    <visual><geometry><sphere radius="0.07"/></geometry><material name="orange"/></visual>
    <collision><origin xyz="0.0 0.0 0.10775" rpy="0 0 0"/><geometry><cylinder radius="0.07" length="0.2155"/></geometry></collision>
    <collision><geometry><sphere radius="0.07"/></geometry></collision>
  </link>
  <joint name="iiwa_joint_6" type="revolute">
    <parent link="iiwa_link_5"/><child link="iiwa_link_6"/>
    <origin xyz="0 0 0.2155" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951024" upper="2.0943951024" effort="300" velocity="2.3561944902"/>
  </joint>
  <link name="iiwa_link_6">
    <visual><origin xyz="0.0 0.0405 0.0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.065" length="0.081"/></geometry><material name="grey"/></visual>
    <visual><geometry><sphere radius="0.065"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0.0 0.0405 0.0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.065" length="0.081"/></geometry></collision>
    <collision><geometry><sphere radius="0.065"/></geometry></collision>
  </link>
  <joint name="iiwa_joint_7" type="revolute">
    <parent link="iiwa_link_6"/><child link="iiwa_link_7"/>
    <origin xyz="0 0.081 0" rpy="-1.5707963267948966 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543261910" upper="3.0543261910" effort="300" velocity="2.3561944902"/>
  </joint>
  <link name="iiwa_link_7">
    <visual><origin xyz="0.0 0.0 0.0225" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.045"/></geometry><material name="orange"/></visual>
    <visual><geometry><sphere radius="0.05"/></geometry><material name="orange"/></visual>
    <collision><origin xyz="0.0 0.0 0.0225" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.045"/></geometry></collision>
    <collision><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <joint name="iiwa_joint_ee" type="fixed">
    <parent link="iiwa_link_7"/><child link="iiwa_link_ee"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
  <link name="iiwa_link_ee"/>
</robot>
