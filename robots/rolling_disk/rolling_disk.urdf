<?xml version="1.0"?>
<!--
  A thin uniform disk (coin) of radius r = 0.3 m and mass m = 1 kg rolling on the ground z = 0.

  Coordinates (nq = nv = 5, all additive) chosen so that no holonomic constraint is left:
    x, y     prismatic: the contact point on the ground, (x, y, 0)
    heading  revolute about the vertical through the contact point (psi); the heading frame's
             x axis is the horizontal forward direction, y the horizontal axle direction
    lean     revolute about the horizontal forward axis through the contact point (phi);
             phi > 0 tilts the disk's top towards -y of the heading frame
    spin     revolute about the axle (theta), its frame at the disk centre, r along the
             tilted "up" axis from the contact point
  The height of the centre is r cos(phi) by construction. The rolling contact acts on the
  "spin" joint: its geometric contact point is the origin of the lean frame, (x, y, 0), for
  every lean, and rolling without slipping reads x' = r theta' cos(psi), y' = r theta' sin(psi).
  The disk lies flat (a singular configuration: heading and spin axes coincide) at phi = +-pi/2.
  Principal moments about the centre: m r^2/4 about the diameters, m r^2/2 about the axle (y).
  The intermediate links are massless. Revolute joints carry wide limits instead of being
  "continuous" so that q holds the angles themselves.
-->
<robot name="rolling_disk">
  <link name="world"/>
  <link name="slider_x"/>
  <link name="contact"/>
  <link name="heading_frame"/>
  <link name="lean_frame"/>
  <link name="disk">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0225" ixy="0" ixz="0" iyy="0.045" iyz="0" izz="0.0225"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.3" length="0.02"/></geometry>
      <material name="coin"><color rgba="0.85 0.65 0.2 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><box size="0.04 0.025 0.28"/></geometry>
      <material name="mark"><color rgba="0.2 0.2 0.25 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.3" length="0.02"/></geometry>
    </collision>
  </link>
  <joint name="x" type="prismatic">
    <parent link="world"/>
    <child link="slider_x"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1e6" upper="1e6" effort="1e6" velocity="1e6"/>
  </joint>
  <joint name="y" type="prismatic">
    <parent link="slider_x"/>
    <child link="contact"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1e6" upper="1e6" effort="1e6" velocity="1e6"/>
  </joint>
  <joint name="heading" type="revolute">
    <parent link="contact"/>
    <child link="heading_frame"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1e6" upper="1e6" effort="1e6" velocity="1e6"/>
  </joint>
  <joint name="lean" type="revolute">
    <parent link="heading_frame"/>
    <child link="lean_frame"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1e6" upper="1e6" effort="1e6" velocity="1e6"/>
  </joint>
  <joint name="spin" type="revolute">
    <parent link="lean_frame"/>
    <child link="disk"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1e6" upper="1e6" effort="1e6" velocity="1e6"/>
  </joint>
</robot>
