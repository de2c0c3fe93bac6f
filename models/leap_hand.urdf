<?xml version="1.0"?>
<!--
  The full LEAP hand (right hand), 16 revolute joints, for Drake. Written for this project from the
  kinematic facts in the project's reference notes (leap_hand_full.md), which were read from the LEAP
  hand's public simulation URDF and rounded to 0.1 mm / 1e-4 rad: the joint chains, origins, rpy, limits,
  effort (0.95 N m) and velocity (8.48 rad/s) limits and the link masses are that file's. The centres of
  mass and inertias are NOT: the public file puts every CoM at the link frame's origin with rough
  inertias; here each CoM is this file's own estimate (stated per link) and each inertia is that of a
  solid box of the size given in the link's comment, so the next engineer can check it.

  Joints are named by the Dynamixel motor IDs, "0".."15". Every joint turns about its frame's -z axis
  (positive angles close the hand). Model angle = LEAP API raw angle - pi (3.14 rad raw is the flat
  home pose, all model angles 0).
  Motor IDs, per finger in the API's order abduction, MCP flexion, PIP, DIP:
    index 0, 1, 2, 3    middle 4, 5, 6, 7    ring 8, 9, 10, 11    thumb 12, 13, 14, 15
  In the kinematic chain the MCP flexion joint comes first from the palm and the abduction second:
    palm_lower -1-> mcp_joint   -0-> pip   -2-> dip   -3-> fingertip   (index)
    palm_lower -5-> mcp_joint_2 -4-> pip_2 -6-> dip_2 -7-> fingertip_2 (middle)
    palm_lower -9-> mcp_joint_3 -8-> pip_3 -10-> dip_3 -11-> fingertip_3 (ring)
    palm_lower -12-> pip_4 -13-> thumb_pip -14-> thumb_dip -15-> thumb_fingertip (thumb)
  Frames of palm_lower: the fingers point along +x when straight, are spaced along y (index at +y,
  ring at -y) and flex towards -z, so the palm faces -z; the thumb base is at x = -0.0694.

  Contact points (from the dex-urdf variant of the LEAP hand): (0, -0.048, 0.015) in fingertip,
  fingertip_2, fingertip_3 and (0, -0.06, -0.015) in thumb_fingertip. Each carries a collision sphere
  of radius 0.008 m (the pad) and a massless fixed child link, index_tip_point, middle_tip_point,
  ring_tip_point, thumb_tip_point, whose origin is the contact point (axes parallel to the tip link's),
  so the contact point's pose can be read by frame name. These points lie on the finger's centreline:
  the tip links' frames sit on the motor-horn side, 15 mm off it along the joint axis.

  Geometry: visuals are boxes (no meshes); collision geometry is only the four pad spheres and one palm
  box. No joint damping or friction; one XL330 transmission per joint, "motor_<ID>" (at the end).
-->
<robot name="leap_hand" xmlns:drake="http://drake.mit.edu">
  <material name="black"><color rgba="0.15 0.15 0.15 1"/></material>
  <material name="white"><color rgba="0.9 0.9 0.9 1"/></material>
  <material name="pad"><color rgba="0.8 0.3 0.3 1"/></material>

  <!-- palm_lower: CoM at the centre of the palm box (x -0.100..-0.008, y -0.095..0.030, z -0.035..0); see the collision comment.
       Inertia: solid box 92 125 35 mm (x y z of this frame), mass 0.237 kg, about the CoM. -->
  <link name="palm_lower">
    <inertial>
      <origin xyz="-0.054 -0.0325 -0.0175" rpy="0 0 0"/>
      <mass value="0.237"/>
      <inertia ixx="3.3279e-04" ixy="0" ixz="0" iyy="1.9136e-04" iyz="0" izz="4.7576e-04"/>
    </inertial>
    <visual>
      <origin xyz="-0.054 -0.0325 -0.0175" rpy="0 0 0"/>
      <geometry><box size="0.092 0.125 0.035"/></geometry>
      <material name="black"/>
    </visual>
    <!-- Palm collision box: the same box as the visual and the inertia. An honest guess, not measured:
         the fingers point along +x and flex towards -z, so the palm face is the box's -z face
         (z = -0.035, about 16 mm below the MCP flexion axes at z = -0.0187, level with the palmar side of
         a straight finger); it ends at x = -0.008 just short of the MCP axes (x = -0.0071), reaches back
         to x = -0.100 past the thumb base (x = -0.0694), and spans y from -0.095 (outer edge of the ring
         finger, whose centreline is at y = -0.082) to +0.030 (the index MCP axis is at y = +0.0231). -->
    <collision name="palm">
      <origin xyz="-0.054 -0.0325 -0.0175" rpy="0 0 0"/>
      <geometry><box size="0.092 0.125 0.035"/></geometry>
    </collision>
  </link>
  <!-- ===================== index finger: motors 0 (abduction), 1 (MCP flexion), 2 (PIP), 3 (DIP) ===================== -->

  <!-- Motor 1: index MCP flexion (first in the chain, from the palm). -->
  <joint name="1" type="revolute">
    <parent link="palm_lower"/>
    <child link="mcp_joint"/>
    <origin xyz="-0.0071 0.0231 -0.0187" rpy="1.5708 1.5708 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.314" upper="2.23" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- mcp_joint: CoM half way to the abduction joint's origin (-0.0122, 0.0381, 0.0145).
       Inertia: solid box 20 40 22 mm (x y z of this frame), mass 0.044 kg, about the CoM. -->
  <link name="mcp_joint">
    <inertial>
      <origin xyz="-0.0061 0.0191 0.0073" rpy="0 0 0"/>
      <mass value="0.044"/>
      <inertia ixx="7.6413e-06" ixy="0" ixz="0" iyy="3.2413e-06" iyz="0" izz="7.3333e-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0061 0.0191 0.0073" rpy="0 0 0"/>
      <geometry><box size="0.02 0.04 0.022"/></geometry>
      <material name="black"/>
    </visual>
  </link>
  <!-- Motor 0: index abduction (second in the chain). -->
  <joint name="0" type="revolute">
    <parent link="mcp_joint"/>
    <child link="pip"/>
    <origin xyz="-0.0122 0.0381 0.0145" rpy="-1.5708 0 1.5708"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.047" upper="1.047" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- pip: CoM half way to the PIP joint's origin (0.0150, 0.0143, -0.0130).
       Inertia: solid box 22 22 20 mm (x y z of this frame), mass 0.032 kg, about the CoM. -->
  <link name="pip">
    <inertial>
      <origin xyz="0.0075 0.0072 -0.0065" rpy="0 0 0"/>
      <mass value="0.032"/>
      <inertia ixx="2.3573e-06" ixy="0" ixz="0" iyy="2.3573e-06" iyz="0" izz="2.5813e-06"/>
    </inertial>
    <visual>
      <origin xyz="0.0075 0.0072 -0.0065" rpy="0 0 0"/>
      <geometry><box size="0.022 0.022 0.02"/></geometry>
      <material name="white"/>
    </visual>
  </link>
  <!-- Motor 2: index PIP flexion. -->
  <joint name="2" type="revolute">
    <parent link="pip"/>
    <child link="dip"/>
    <origin xyz="0.015 0.0143 -0.013" rpy="1.5708 -1.5708 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.506" upper="1.885" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- dip: CoM half way to the DIP joint's origin (0, -0.0361, 0.0002), moved 15 mm along +z onto the finger's centreline (where the contact point also lies).
       Inertia: solid box 24 40 24 mm (x y z of this frame), mass 0.037 kg, about the CoM. -->
  <link name="dip">
    <inertial>
      <origin xyz="0 -0.0181 0.015" rpy="0 0 0"/>
      <mass value="0.037"/>
      <inertia ixx="6.7093e-06" ixy="0" ixz="0" iyy="3.5520e-06" iyz="0" izz="6.7093e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.0181 0.015" rpy="0 0 0"/>
      <geometry><box size="0.024 0.04 0.024"/></geometry>
      <material name="black"/>
    </visual>
  </link>
  <!-- Motor 3: index DIP flexion. -->
  <joint name="3" type="revolute">
    <parent link="dip"/>
    <child link="fingertip"/>
    <origin xyz="0 -0.0361 0.0002" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.366" upper="2.042" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- fingertip: CoM half way to the contact point (0, -0.048, 0.015) along the centreline (z = 0.015).
       Inertia: solid box 18 48 18 mm (x y z of this frame), mass 0.016 kg, about the CoM. -->
  <link name="fingertip">
    <inertial>
      <origin xyz="0 -0.024 0.015" rpy="0 0 0"/>
      <mass value="0.016"/>
      <inertia ixx="3.5040e-06" ixy="0" ixz="0" iyy="8.6400e-07" iyz="0" izz="3.5040e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.024 0.015" rpy="0 0 0"/>
      <geometry><box size="0.018 0.048 0.018"/></geometry>
      <material name="white"/>
    </visual>
    <visual>
      <origin xyz="0 -0.048 0.015" rpy="0 0 0"/>
      <geometry><sphere radius="0.008"/></geometry>
      <material name="pad"/>
    </visual>
    <collision name="pad">
      <origin xyz="0 -0.048 0.015" rpy="0 0 0"/>
      <geometry><sphere radius="0.008"/></geometry>
    </collision>
  </link>
  <!-- The index fingertip's contact point, centre of its pad sphere. -->
  <joint name="index_tip_point_joint" type="fixed">
    <parent link="fingertip"/>
    <child link="index_tip_point"/>
    <origin xyz="0 -0.048 0.015" rpy="0 0 0"/>
  </joint>
  <link name="index_tip_point"/>

  <!-- ===================== middle finger: motors 4 (abduction), 5 (MCP flexion), 6 (PIP), 7 (DIP) ===================== -->

  <!-- Motor 5: middle MCP flexion (first in the chain, from the palm). -->
  <joint name="5" type="revolute">
    <parent link="palm_lower"/>
    <child link="mcp_joint_2"/>
    <origin xyz="-0.0071 -0.0224 -0.0187" rpy="1.5708 1.5708 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.314" upper="2.23" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- mcp_joint_2: CoM half way to the abduction joint's origin (-0.0122, 0.0381, 0.0145).
       Inertia: solid box 20 40 22 mm (x y z of this frame), mass 0.044 kg, about the CoM. -->
  <link name="mcp_joint_2">
    <inertial>
      <origin xyz="-0.0061 0.0191 0.0073" rpy="0 0 0"/>
      <mass value="0.044"/>
      <inertia ixx="7.6413e-06" ixy="0" ixz="0" iyy="3.2413e-06" iyz="0" izz="7.3333e-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0061 0.0191 0.0073" rpy="0 0 0"/>
      <geometry><box size="0.02 0.04 0.022"/></geometry>
      <material name="black"/>
    </visual>
  </link>
  <!-- Motor 4: middle abduction (second in the chain). -->
  <joint name="4" type="revolute">
    <parent link="mcp_joint_2"/>
    <child link="pip_2"/>
    <origin xyz="-0.0122 0.0381 0.0145" rpy="-1.5708 0 1.5708"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.047" upper="1.047" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- pip_2: CoM half way to the PIP joint's origin (0.0150, 0.0143, -0.0130).
       Inertia: solid box 22 22 20 mm (x y z of this frame), mass 0.032 kg, about the CoM. -->
  <link name="pip_2">
    <inertial>
      <origin xyz="0.0075 0.0072 -0.0065" rpy="0 0 0"/>
      <mass value="0.032"/>
      <inertia ixx="2.3573e-06" ixy="0" ixz="0" iyy="2.3573e-06" iyz="0" izz="2.5813e-06"/>
    </inertial>
    <visual>
      <origin xyz="0.0075 0.0072 -0.0065" rpy="0 0 0"/>
      <geometry><box size="0.022 0.022 0.02"/></geometry>
      <material name="white"/>
    </visual>
  </link>
  <!-- Motor 6: middle PIP flexion. -->
  <joint name="6" type="revolute">
    <parent link="pip_2"/>
    <child link="dip_2"/>
    <origin xyz="0.015 0.0143 -0.013" rpy="1.5708 -1.5708 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.506" upper="1.885" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- dip_2: CoM half way to the DIP joint's origin (0, -0.0361, 0.0002), moved 15 mm along +z onto the finger's centreline (where the contact point also lies).
       Inertia: solid box 24 40 24 mm (x y z of this frame), mass 0.037 kg, about the CoM. -->
  <link name="dip_2">
    <inertial>
      <origin xyz="0 -0.0181 0.015" rpy="0 0 0"/>
      <mass value="0.037"/>
      <inertia ixx="6.7093e-06" ixy="0" ixz="0" iyy="3.5520e-06" iyz="0" izz="6.7093e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.0181 0.015" rpy="0 0 0"/>
      <geometry><box size="0.024 0.04 0.024"/></geometry>
      <material name="black"/>
    </visual>
  </link>
  <!-- Motor 7: middle DIP flexion. -->
  <joint name="7" type="revolute">
    <parent link="dip_2"/>
    <child link="fingertip_2"/>
    <origin xyz="0 -0.0361 0.0002" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.366" upper="2.042" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- fingertip_2: CoM half way to the contact point (0, -0.048, 0.015) along the centreline (z = 0.015).
       Inertia: solid box 18 48 18 mm (x y z of this frame), mass 0.016 kg, about the CoM. -->
  <link name="fingertip_2">
    <inertial>
      <origin xyz="0 -0.024 0.015" rpy="0 0 0"/>
      <mass value="0.016"/>
      <inertia ixx="3.5040e-06" ixy="0" ixz="0" iyy="8.6400e-07" iyz="0" izz="3.5040e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.024 0.015" rpy="0 0 0"/>
      <geometry><box size="0.018 0.048 0.018"/></geometry>
      <material name="white"/>
    </visual>
    <visual>
      <origin xyz="0 -0.048 0.015" rpy="0 0 0"/>
      <geometry><sphere radius="0.008"/></geometry>
      <material name="pad"/>
    </visual>
    <collision name="pad">
      <origin xyz="0 -0.048 0.015" rpy="0 0 0"/>
      <geometry><sphere radius="0.008"/></geometry>
    </collision>
  </link>
  <!-- The middle fingertip's contact point, centre of its pad sphere. -->
  <joint name="middle_tip_point_joint" type="fixed">
    <parent link="fingertip_2"/>
    <child link="middle_tip_point"/>
    <origin xyz="0 -0.048 0.015" rpy="0 0 0"/>
  </joint>
  <link name="middle_tip_point"/>

  <!-- ===================== ring finger: motors 8 (abduction), 9 (MCP flexion), 10 (PIP), 11 (DIP) ===================== -->

  <!-- Motor 9: ring MCP flexion (first in the chain, from the palm). -->
  <joint name="9" type="revolute">
    <parent link="palm_lower"/>
    <child link="mcp_joint_3"/>
    <origin xyz="-0.0071 -0.0678 -0.0187" rpy="1.5708 1.5708 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.314" upper="2.23" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- mcp_joint_3: CoM half way to the abduction joint's origin (-0.0122, 0.0381, 0.0145).
       Inertia: solid box 20 40 22 mm (x y z of this frame), mass 0.044 kg, about the CoM. -->
  <link name="mcp_joint_3">
    <inertial>
      <origin xyz="-0.0061 0.0191 0.0073" rpy="0 0 0"/>
      <mass value="0.044"/>
      <inertia ixx="7.6413e-06" ixy="0" ixz="0" iyy="3.2413e-06" iyz="0" izz="7.3333e-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0061 0.0191 0.0073" rpy="0 0 0"/>
      <geometry><box size="0.02 0.04 0.022"/></geometry>
      <material name="black"/>
    </visual>
  </link>
  <!-- Motor 8: ring abduction (second in the chain). -->
  <joint name="8" type="revolute">
    <parent link="mcp_joint_3"/>
    <child link="pip_3"/>
    <origin xyz="-0.0122 0.0381 0.0145" rpy="-1.5708 0 1.5708"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.047" upper="1.047" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- pip_3: CoM half way to the PIP joint's origin (0.0150, 0.0143, -0.0130).
       Inertia: solid box 22 22 20 mm (x y z of this frame), mass 0.032 kg, about the CoM. -->
  <link name="pip_3">
    <inertial>
      <origin xyz="0.0075 0.0072 -0.0065" rpy="0 0 0"/>
      <mass value="0.032"/>
      <inertia ixx="2.3573e-06" ixy="0" ixz="0" iyy="2.3573e-06" iyz="0" izz="2.5813e-06"/>
    </inertial>
    <visual>
      <origin xyz="0.0075 0.0072 -0.0065" rpy="0 0 0"/>
      <geometry><box size="0.022 0.022 0.02"/></geometry>
      <material name="white"/>
    </visual>
  </link>
  <!-- Motor 10: ring PIP flexion. -->
  <joint name="10" type="revolute">
    <parent link="pip_3"/>
    <child link="dip_3"/>
    <origin xyz="0.015 0.0143 -0.013" rpy="1.5708 -1.5708 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.506" upper="1.885" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- dip_3: CoM half way to the DIP joint's origin (0, -0.0361, 0.0002), moved 15 mm along +z onto the finger's centreline (where the contact point also lies).
       Inertia: solid box 24 40 24 mm (x y z of this frame), mass 0.037 kg, about the CoM. -->
  <link name="dip_3">
    <inertial>
      <origin xyz="0 -0.0181 0.015" rpy="0 0 0"/>
      <mass value="0.037"/>
      <inertia ixx="6.7093e-06" ixy="0" ixz="0" iyy="3.5520e-06" iyz="0" izz="6.7093e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.0181 0.015" rpy="0 0 0"/>
      <geometry><box size="0.024 0.04 0.024"/></geometry>
      <material name="black"/>
    </visual>
  </link>
  <!-- Motor 11: ring DIP flexion. -->
  <joint name="11" type="revolute">
    <parent link="dip_3"/>
    <child link="fingertip_3"/>
    <origin xyz="0 -0.0361 0.0002" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.366" upper="2.042" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- fingertip_3: CoM half way to the contact point (0, -0.048, 0.015) along the centreline (z = 0.015).
       Inertia: solid box 18 48 18 mm (x y z of this frame), mass 0.016 kg, about the CoM. -->
  <link name="fingertip_3">
    <inertial>
      <origin xyz="0 -0.024 0.015" rpy="0 0 0"/>
      <mass value="0.016"/>
      <inertia ixx="3.5040e-06" ixy="0" ixz="0" iyy="8.6400e-07" iyz="0" izz="3.5040e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.024 0.015" rpy="0 0 0"/>
      <geometry><box size="0.018 0.048 0.018"/></geometry>
      <material name="white"/>
    </visual>
    <visual>
      <origin xyz="0 -0.048 0.015" rpy="0 0 0"/>
      <geometry><sphere radius="0.008"/></geometry>
      <material name="pad"/>
    </visual>
    <collision name="pad">
      <origin xyz="0 -0.048 0.015" rpy="0 0 0"/>
      <geometry><sphere radius="0.008"/></geometry>
    </collision>
  </link>
  <!-- The ring fingertip's contact point, centre of its pad sphere. -->
  <joint name="ring_tip_point_joint" type="fixed">
    <parent link="fingertip_3"/>
    <child link="ring_tip_point"/>
    <origin xyz="0 -0.048 0.015" rpy="0 0 0"/>
  </joint>
  <link name="ring_tip_point"/>

  <!-- ===================== thumb: motors 12 (base rotation), 13, 14, 15 ===================== -->

  <!-- Motor 12: thumb base, about palm -x: swings the thumb from the palm plane (+y) to in front of the palm (-z). -->
  <joint name="12" type="revolute">
    <parent link="palm_lower"/>
    <child link="pip_4"/>
    <origin xyz="-0.0694 -0.0012 -0.0216" rpy="0 1.5708 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.349" upper="2.094" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- pip_4: CoM half way to joint 13's origin (0, 0.0143, -0.0130).
       Inertia: solid box 20 22 22 mm (x y z of this frame), mass 0.032 kg, about the CoM. -->
  <link name="pip_4">
    <inertial>
      <origin xyz="0 0.0072 -0.0065" rpy="0 0 0"/>
      <mass value="0.032"/>
      <inertia ixx="2.5813e-06" ixy="0" ixz="0" iyy="2.3573e-06" iyz="0" izz="2.3573e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0.0072 -0.0065" rpy="0 0 0"/>
      <geometry><box size="0.02 0.022 0.022"/></geometry>
      <material name="white"/>
    </visual>
  </link>
  <!-- Motor 13: thumb, second joint. -->
  <joint name="13" type="revolute">
    <parent link="pip_4"/>
    <child link="thumb_pip"/>
    <origin xyz="0 0.0143 -0.013" rpy="1.5708 -1.5708 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.47" upper="2.443" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- thumb_pip: a light bracket; CoM half way to joint 14's origin (0, 0.0145, -0.0170).
       Inertia: solid box 10 16 18 mm (x y z of this frame), mass 0.003 kg, about the CoM. -->
  <link name="thumb_pip">
    <inertial>
      <origin xyz="0 0.0073 -0.0085" rpy="0 0 0"/>
      <mass value="0.003"/>
      <inertia ixx="1.4500e-07" ixy="0" ixz="0" iyy="1.0600e-07" iyz="0" izz="8.9000e-08"/>
    </inertial>
    <visual>
      <origin xyz="0 0.0073 -0.0085" rpy="0 0 0"/>
      <geometry><box size="0.01 0.016 0.018"/></geometry>
      <material name="black"/>
    </visual>
  </link>
  <!-- Motor 14: thumb, third joint. -->
  <joint name="14" type="revolute">
    <parent link="thumb_pip"/>
    <child link="thumb_dip"/>
    <origin xyz="0 0.0145 -0.017" rpy="-1.5708 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.2" upper="1.9" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- thumb_dip: CoM half way to joint 15's origin (0, 0.0466, 0.0002), moved 15 mm along -z onto the thumb's centreline (where the contact point also lies).
       Inertia: solid box 20 46 24 mm (x y z of this frame), mass 0.038 kg, about the CoM. -->
  <link name="thumb_dip">
    <inertial>
      <origin xyz="0 0.0233 -0.015" rpy="0 0 0"/>
      <mass value="0.038"/>
      <inertia ixx="8.5247e-06" ixy="0" ixz="0" iyy="3.0907e-06" iyz="0" izz="7.9673e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0.0233 -0.015" rpy="0 0 0"/>
      <geometry><box size="0.02 0.046 0.024"/></geometry>
      <material name="white"/>
    </visual>
  </link>
  <!-- Motor 15: thumb, distal joint. -->
  <joint name="15" type="revolute">
    <parent link="thumb_dip"/>
    <child link="thumb_fingertip"/>
    <origin xyz="0 0.0466 0.0002" rpy="0 0 3.1416"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.34" upper="1.88" effort="0.95" velocity="8.48"/>
  </joint>

  <!-- thumb_fingertip: CoM half way to the contact point (0, -0.06, -0.015) along the centreline (z = -0.015).
       Inertia: solid box 20 60 20 mm (x y z of this frame), mass 0.049 kg, about the CoM. -->
  <link name="thumb_fingertip">
    <inertial>
      <origin xyz="0 -0.03 -0.015" rpy="0 0 0"/>
      <mass value="0.049"/>
      <inertia ixx="1.6333e-05" ixy="0" ixz="0" iyy="3.2667e-06" iyz="0" izz="1.6333e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.03 -0.015" rpy="0 0 0"/>
      <geometry><box size="0.02 0.06 0.02"/></geometry>
      <material name="black"/>
    </visual>
    <visual>
      <origin xyz="0 -0.06 -0.015" rpy="0 0 0"/>
      <geometry><sphere radius="0.008"/></geometry>
      <material name="pad"/>
    </visual>
    <collision name="pad">
      <origin xyz="0 -0.06 -0.015" rpy="0 0 0"/>
      <geometry><sphere radius="0.008"/></geometry>
    </collision>
  </link>
  <!-- The thumb's contact point, centre of its pad sphere. -->
  <joint name="thumb_tip_point_joint" type="fixed">
    <parent link="thumb_fingertip"/>
    <child link="thumb_tip_point"/>
    <origin xyz="0 -0.06 -0.015" rpy="0 0 0"/>
  </joint>
  <link name="thumb_tip_point"/>

  <!-- One XL330-M288-T per joint, as in leap_finger.urdf: the rotor's inertia and the gear ratio give the
       reflected inertia (2.1641e-8 x 288.4^2 = 1.8e-3 kg m^2) that a controller's damping needs. -->
  <transmission name="transmission_0">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="0"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_0">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="transmission_1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_1">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="transmission_2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="2"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_2">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="transmission_3">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="3"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_3">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="transmission_4">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="4"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_4">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="transmission_5">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="5"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_5">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="transmission_6">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="6"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_6">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="transmission_7">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="7"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_7">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="transmission_8">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="8"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_8">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="transmission_9">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="9"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_9">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="transmission_10">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="10"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_10">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="transmission_11">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="11"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_11">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="transmission_12">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="12"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_12">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="transmission_13">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="13"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_13">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="transmission_14">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="14"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_14">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
  <transmission name="transmission_15">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="15"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor_15">
      <drake:rotor_inertia value="2.1641e-8"/>
      <drake:gear_ratio value="288.4"/>
    </actuator>
  </transmission>
</robot>
