<?xml version="1.0"?>
<!--
  The planar 2-link arm of our notes, ik_service's default robot.
  Two revolute joints about z, links of l1 = l2 = 1 m along x:
    x(theta) = l1 cos(theta1) + l2 cos(theta1 + theta2)
    y(theta) = l1 sin(theta1) + l2 sin(theta1 + theta2)
  tool0 is the tip, at the end of link2. The arm moves in the xy plane of
  base_link, so only a position target is meaningful (orientation_weight 0).
-->
<robot name="two_link">
  <link name="base_link">
    <visual>
      <geometry>
        <cylinder radius="0.1" length="0.1"/>
      </geometry>
    </visual>
  </link>

  <link name="link1">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0834" iyz="0" izz="0.0834"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="1.0 0.05 0.05"/>
      </geometry>
    </visual>
  </link>

  <link name="link2">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0834" iyz="0" izz="0.0834"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="1.0 0.05 0.05"/>
      </geometry>
    </visual>
  </link>

  <link name="tool0"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="10.0" velocity="2.0"/>
  </joint>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="10.0" velocity="2.0"/>
  </joint>

  <joint name="tool0_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool0"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
