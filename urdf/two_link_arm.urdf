<?xml version='1.0' encoding='utf-8'?>
<robot name="two_link_arm">
  <link name="base_link">
    <visual name="base_visual">
      <geometry>
        <box size="0.1 0.1 0.1"/>
      </geometry>
      <origin xyz="0.0 0.0 -0.05" rpy="0.0 -0.0 0.0"/>
      <material name="grey">
        <color rgba="0.5 0.5 0.5 1.0"/>
      </material>
    </visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0.0 0.25 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="5.0"/>
      <inertia ixx="0.104" ixy="0.0" ixz="0.0" iyy="0.00104" iyz="0.0" izz="0.104"/>
    </inertial>
    <visual name="link1_visual">
      <geometry>
        <cylinder radius="0.025" length="0.5"/>
      </geometry>
      <origin xyz="0.0 0.25 0.0" rpy="-1.5707963267948966 -0.0 0.0"/>
      <material name="link1_color">
        <color rgba="0.2 0.45 0.8 1.0"/>
      </material>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.0 0.25 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="5.0"/>
      <inertia ixx="0.104" ixy="0.0" ixz="0.0" iyy="0.00104" iyz="0.0" izz="0.104"/>
    </inertial>
    <visual name="link2_visual">
      <geometry>
        <cylinder radius="0.025" length="0.5"/>
      </geometry>
      <origin xyz="0.0 0.25 0.0" rpy="-1.5707963267948966 -0.0 0.0"/>
      <material name="link2_color">
        <color rgba="0.85 0.4 0.15 1.0"/>
      </material>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="500.0" velocity="10.0" lower="-3.141592653589793" upper="3.141592653589793"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.0 0.5 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="500.0" velocity="10.0" lower="-3.141592653589793" upper="3.141592653589793"/>
  </joint>
</robot>
