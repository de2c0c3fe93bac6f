<?xml version="1.0"?>
<!--
  LEAP hand index finger as the planar 3R chain of the stiffness-perception paper.

  Frame "palm" is the hand frame H. The three flexion axes are parallel to H's z axis, the finger
  points along +x when straight and curls towards +y (LEAP convention: positive angles close the
  finger; model angle = motor angle - pi). The abduction joint (LEAP motor 0) is held at zero and is a
  fixed joint here. Motor IDs: mcp_flexion = 1, pip = 2, dip = 3.

  Geometry and masses from the public LEAP URDF (right hand): L1 = 0.0531 m (abduction axis at
  0.0381 m along it), L2 = 0.0361 m, L3 = 0.048 m to the fingertip contact point.
  Centres of mass are put at the middle of each segment (the public URDF puts them at the joint frames,
  which is not physical); inertias are those of slender rods, of order 1e-6..1e-5 kg m^2.
  Effort is the XL330-M288-T stall torque at 5 V (0.52 N m); velocity 8.48 rad/s.
-->
<robot name="leap_finger" xmlns:drake="http://drake.mit.edu">
  <link name="palm">
    <visual>
      <origin xyz="-0.03 0 0"/>
      <geometry><box size="0.05 0.03 0.02"/></geometry>
      <material name="black"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
  </link>

  <joint name="mcp_flexion" type="revolute">
    <parent link="palm"/>
    <child link="mcp_bracket"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.314" upper="2.23" effort="0.52" velocity="8.48"/>
  </joint>

  <link name="mcp_bracket">
    <inertial>
      <origin xyz="0.019 0 0"/>
      <mass value="0.044"/>
      <inertia ixx="3e-6" ixy="0" ixz="0" iyy="6e-6" iyz="0" izz="6e-6"/>
    </inertial>
    <visual>
      <origin xyz="0.019 0 0"/>
      <geometry><box size="0.030 0.018 0.018"/></geometry>
      <material name="black"/>
    </visual>
  </link>

  <!-- LEAP joint "0" (abduction), held at zero in this work. -->
  <joint name="abduction" type="fixed">
    <parent link="mcp_bracket"/>
    <child link="proximal"/>
    <origin xyz="0.0381 0 0"/>
  </joint>

  <link name="proximal">
    <inertial>
      <origin xyz="0.0075 0 0"/>
      <mass value="0.032"/>
      <inertia ixx="2e-6" ixy="0" ixz="0" iyy="2e-6" iyz="0" izz="2e-6"/>
    </inertial>
    <visual>
      <origin xyz="0.0075 0 0"/>
      <geometry><box size="0.012 0.018 0.018"/></geometry>
      <material name="white"><color rgba="0.9 0.9 0.9 1"/></material>
    </visual>
    <collision>
      <origin xyz="-0.012 0 0"/>
      <geometry><box size="0.040 0.016 0.016"/></geometry>
    </collision>
  </link>

  <joint name="pip" type="revolute">
    <parent link="proximal"/>
    <child link="middle"/>
    <origin xyz="0.015 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.506" upper="1.885" effort="0.52" velocity="8.48"/>
  </joint>

  <link name="middle">
    <inertial>
      <origin xyz="0.018 0 0"/>
      <mass value="0.037"/>
      <inertia ixx="2e-6" ixy="0" ixz="0" iyy="4e-6" iyz="0" izz="4e-6"/>
    </inertial>
    <visual>
      <origin xyz="0.018 0 0"/>
      <geometry><box size="0.030 0.018 0.018"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <origin xyz="0.018 0 0"/>
      <geometry><box size="0.024 0.016 0.016"/></geometry>
    </collision>
  </link>

  <joint name="dip" type="revolute">
    <parent link="middle"/>
    <child link="distal"/>
    <origin xyz="0.0361 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.366" upper="2.042" effort="0.52" velocity="8.48"/>
  </joint>

  <link name="distal">
    <inertial>
      <origin xyz="0.024 0 0"/>
      <mass value="0.016"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="3e-6" iyz="0" izz="3e-6"/>
    </inertial>
    <visual>
      <origin xyz="0.022 0 0"/>
      <geometry><box size="0.036 0.016 0.016"/></geometry>
      <material name="white"/>
    </visual>
    <visual>
      <origin xyz="0.040 0 0"/>
      <geometry><sphere radius="0.008"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0.036 0 0"/>
      <geometry><sphere radius="0.008"/></geometry>
    </collision>
  </link>

  <!-- Fingertip contact point, 0.048 m along the distal segment (L3). -->
  <frame name="fingertip" link="distal" xyz="0.048 0 0" rpy="0 0 0"/>

  <transmission name="mcp_flexion_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="mcp_flexion"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="mcp_flexion_motor">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="pip_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="pip"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="pip_motor">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="dip_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="dip"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="dip_motor">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
</robot>
