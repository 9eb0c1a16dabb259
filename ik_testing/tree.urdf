<?xml version="1.0" encoding="utf-8"?>
<!-- A tree with every joint type: base -> a -> b -> tool on one branch, a -> finger on a second, base -> flyer -> plane on a third; a non-unit axis, rpy origins and a mimic joint. (ik_testing.robots.TREE) -->
<robot name="tree">
  <link name="base"/><link name="a"/><link name="b"/><link name="tool"/>
  <link name="finger"/><link name="finger2"/><link name="flyer"/><link name="plane"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="a"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.4 -0.5 0.6"/>
    <axis xyz="0 0 2"/>
    <limit lower="-1.5" upper="2.5" effort="10" velocity="3"/>
  </joint>
  <joint name="j2" type="continuous">
    <parent link="a"/><child link="b"/>
    <origin xyz="1 0 0"/>
    <axis xyz="1 1 0"/>
  </joint>
  <joint name="j3" type="prismatic">
    <parent link="b"/><child link="tool"/>
    <origin rpy="0 0 1.5707963267948966"/>
    <limit lower="0" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <joint name="finger_joint" type="revolute">
    <parent link="a"/><child link="finger"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="finger2_joint" type="revolute">
    <parent link="finger"/><child link="finger2"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="2" effort="1" velocity="1"/>
    <mimic joint="finger_joint" multiplier="2" offset="0.1"/>
  </joint>
  <joint name="free" type="floating">
    <parent link="base"/><child link="flyer"/>
    <origin xyz="0 0 1"/>
  </joint>
  <joint name="slide" type="planar">
    <parent link="flyer"/><child link="plane"/>
    <axis xyz="0 0 1"/>
  </joint>
  <transmission name="t1">
    <joint name="j1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
  </transmission>
</robot>
