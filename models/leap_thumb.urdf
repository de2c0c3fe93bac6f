<?xml version="1.0"?>
<!--
  The LEAP thumb, frozen (its motors 12-15 hold position), as the rigid support opposite the
  index fingertip. Frame "thumb" sits on the thumb pad, its x axis pointing away from the finger;
  the factory welds it to the palm on the far side of the grasped object.
-->
<robot name="leap_thumb">
  <link name="thumb">
    <visual>
      <origin xyz="0.025 0 0"/>
      <geometry><box size="0.05 0.02 0.02"/></geometry>
      <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
    </visual>
    <collision>
      <origin xyz="0.025 0 0"/>
      <geometry><box size="0.05 0.02 0.02"/></geometry>
    </collision>
  </link>
</robot>
