<?xml version="1.0"?>
<!--
  The P6R redundant robot of the seed paper (Table 1, DESIGN §2): a prismatic rail j1 along
  −y, then j2 about −y at the rail, j3 and j4 about z, and a spherical wrist j5 (x), j6 (z),
  j7 (x). a2 = 0.60, a3 = 0.50, a4 = 0.30, d4 = 0.10 m. The base frame sits at the rail joint
  with Table 1's axis directions; at the zero posture every link frame is parallel to it.
  Joint 3 is at (a2, 0, 0), joint 4 at (a2 + a3, 0, 0), the wrist centre at (a2 + a3 + a4, 0, −d4).
-->
<robot name="p6r">
  <material name="rail"><color rgba="0.35 0.35 0.4 1"/></material>
  <material name="arm"><color rgba="0.9 0.55 0.1 1"/></material>
  <material name="wrist"><color rgba="0.2 0.45 0.8 1"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.13" rpy="0 0 0"/>
      <geometry><box size="0.16 2.4 0.06"/></geometry>
      <material name="rail"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.13" rpy="0 0 0"/>
      <geometry><box size="0.16 2.4 0.06"/></geometry>
    </collision>
  </link>

  <joint name="j1" type="prismatic">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.0" upper="1.0" effort="800" velocity="0.5"/>
  </joint>

  <link name="link1">
    <visual>
      <origin xyz="0 0 -0.07" rpy="0 0 0"/>
      <geometry><box size="0.22 0.22 0.06"/></geometry>
      <material name="rail"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.07" rpy="0 0 0"/>
      <geometry><box size="0.22 0.22 0.06"/></geometry>
    </collision>
  </link>

  <joint name="j2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.05" upper="3.05" effort="300" velocity="1.5"/>
  </joint>

  <link name="link2">
    <visual>
      <origin xyz="0.30 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.60"/></geometry>
      <material name="arm"/>
    </visual>
    <collision>
      <origin xyz="0.30 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.60"/></geometry>
    </collision>
  </link>

  <joint name="j3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.60 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="200" velocity="1.8"/>
  </joint>

  <link name="link3">
    <visual>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.50"/></geometry>
      <material name="arm"/>
    </visual>
    <collision>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.50"/></geometry>
    </collision>
  </link>

  <joint name="j4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.50 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="120" velocity="2.0"/>
  </joint>

  <link name="link4">
    <visual>
      <origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.30"/></geometry>
      <material name="arm"/>
    </visual>
    <visual>
      <origin xyz="0.30 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.10"/></geometry>
      <material name="arm"/>
    </visual>
    <collision>
      <origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.30"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.30 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.10"/></geometry>
    </collision>
  </link>

  <joint name="j5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.30 0 -0.10" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.05" upper="3.05" effort="40" velocity="3.0"/>
  </joint>

  <link name="link5">
    <visual>
      <geometry><sphere radius="0.04"/></geometry>
      <material name="wrist"/>
    </visual>
    <collision>
      <geometry><sphere radius="0.04"/></geometry>
    </collision>
  </link>

  <joint name="j6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.3" upper="2.3" effort="40" velocity="3.0"/>
  </joint>

  <link name="link6">
    <visual>
      <origin xyz="0.04 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.08"/></geometry>
      <material name="wrist"/>
    </visual>
    <collision>
      <origin xyz="0.04 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.08"/></geometry>
    </collision>
  </link>

  <joint name="j7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.28" upper="6.28" effort="20" velocity="4.0"/>
  </joint>

  <link name="link7">
    <visual>
      <origin xyz="0.10 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.04"/></geometry>
      <material name="wrist"/>
    </visual>
    <collision>
      <origin xyz="0.10 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.04"/></geometry>
    </collision>
  </link>

  <joint name="tool" type="fixed">
    <parent link="link7"/>
    <child link="tool0"/>
    <origin xyz="0.12 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool0"/>
</robot>
