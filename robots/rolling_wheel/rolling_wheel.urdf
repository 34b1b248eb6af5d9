<?xml version="1.0"?>
<!--
  The rolling wheel of the velocity-correction paper (Block & McClamroch's example).

  Generalized coordinates in Pinocchio's order:  q = [x, y, phi, theta]
    x, y   position of the wheel centre over the ground (= the contact point, the wheel is upright)
    phi    heading, measured from the world x axis
    theta  rolling angle about the axle
  The paper orders them q = [x, y, theta, phi]; pin_nh.scenes maps between the two.

  The chain is built so that Pinocchio's mass matrix is exactly the identity, as in the paper:
  all the mass (1 kg) sits at the wheel centre, which lies on both rotation axes, and the wheel
  inertia is the identity (1 kg m^2 about every axis), so no term couples the four coordinates.
  Radius 1 m: the rolling constraint reads  x' = cos(phi) theta',  y' = sin(phi) theta'.
  The revolute joints carry wide limits instead of being "continuous" so that q holds the
  angles themselves (nq = nv = 4), not their cosine and sine.
-->
<robot name="rolling_wheel">
  <link name="world"/>
  <link name="slider_x"/>
  <link name="slider_y"/>
  <link name="fork"/>
  <link name="wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="1.0" ixy="0" ixz="0" iyy="1.0" iyz="0" izz="1.0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="1.0" length="0.25"/></geometry>
      <material name="tyre"><color rgba="0.15 0.15 0.18 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><box size="0.9 0.27 0.08"/></geometry>
      <material name="spoke"><color rgba="0.95 0.55 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="1.0" length="0.25"/></geometry>
    </collision>
  </link>
  <joint name="x" type="prismatic">
    <parent link="world"/>
    <child link="slider_x"/>
    <origin xyz="0 0 1.0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1e6" upper="1e6" effort="1e6" velocity="1e6"/>
  </joint>
  <joint name="y" type="prismatic">
    <parent link="slider_x"/>
    <child link="slider_y"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1e6" upper="1e6" effort="1e6" velocity="1e6"/>
  </joint>
  <joint name="phi" type="revolute">
    <parent link="slider_y"/>
    <child link="fork"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1e6" upper="1e6" effort="1e6" velocity="1e6"/>
  </joint>
  <joint name="theta" type="revolute">
    <parent link="fork"/>
    <child link="wheel"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1e6" upper="1e6" effort="1e6" velocity="1e6"/>
  </joint>
</robot>
