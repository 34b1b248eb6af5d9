<?xml version="1.0"?>
<!--
  A differential-drive robot: two driven wheels on one axle and a passive swivel caster.

  Frames (metres), with a planar root joint the model's base frame lies on the ground plane
  z = 0 under the middle of the drive axle, x forward, y to the left:
    wheel_left_joint / wheel_right_joint   drive wheels, radius 0.08, centres (0, +-0.2, 0.08),
                                           axle along y (continuous joints)
    caster_swivel_joint                    vertical swivel axis at (-0.25, 0, 0.10)
    caster_wheel_joint                     caster wheel, radius 0.04, centre 0.04 behind the
                                           swivel axis (trail) at height 0.04, axle along y
  Chassis centre of mass 0.05 ahead of the axle, on the centre line: the robot is mirror
  symmetric about its x-z plane, so equal torques drive it straight. All inertias are
  diagonal in their link frames (solid box and cylinders).
  Every wheel touches z = 0 with its centre at height = radius, which is what a rolling
  contact (wheel centre = joint origin) needs.
-->
<robot name="diff_drive">
  <link name="base_footprint"/>
  <link name="chassis">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="8.0"/>
      <!-- solid box 0.50 x 0.36 x 0.12 -->
      <inertia ixx="0.0960" ixy="0" ixz="0" iyy="0.1763333333333333" iyz="0" izz="0.2530666666666667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.50 0.36 0.12"/></geometry>
      <material name="body"><color rgba="0.2 0.45 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.50 0.36 0.12"/></geometry>
    </collision>
  </link>
  <joint name="chassis_joint" type="fixed">
    <parent link="base_footprint"/>
    <child link="chassis"/>
    <origin xyz="0.05 0 0.14" rpy="0 0 0"/>
  </joint>

  <link name="wheel_left_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <!-- solid cylinder r = 0.08, length 0.03, axis y -->
      <inertia ixx="0.0008375" ixy="0" ixz="0" iyy="0.0016" iyz="0" izz="0.0008375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.08" length="0.03"/></geometry>
      <material name="tyre"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.08" length="0.03"/></geometry>
    </collision>
  </link>
  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_footprint"/>
    <child link="wheel_left_link"/>
    <origin xyz="0 0.2 0.08" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="wheel_right_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0008375" ixy="0" ixz="0" iyy="0.0016" iyz="0" izz="0.0008375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.08" length="0.03"/></geometry>
      <material name="tyre"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.08" length="0.03"/></geometry>
    </collision>
  </link>
  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_footprint"/>
    <child link="wheel_right_link"/>
    <origin xyz="0 -0.2 0.08" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="caster_fork_link">
    <inertial>
      <origin xyz="-0.02 0 -0.02" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.00005" ixy="0" ixz="0" iyy="0.00005" iyz="0" izz="0.00004"/>
    </inertial>
    <visual>
      <origin xyz="-0.02 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.06 0.03 0.04"/></geometry>
      <material name="fork"><color rgba="0.7 0.7 0.7 1"/></material>
    </visual>
  </link>
  <joint name="caster_swivel_joint" type="continuous">
    <parent link="base_footprint"/>
    <child link="caster_fork_link"/>
    <origin xyz="-0.25 0 0.10" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>

  <link name="caster_wheel_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.15"/>
      <!-- solid cylinder r = 0.04, length 0.02, axis y -->
      <inertia ixx="0.000065" ixy="0" ixz="0" iyy="0.00012" iyz="0" izz="0.000065"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.04" length="0.02"/></geometry>
      <material name="tyre"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.04" length="0.02"/></geometry>
    </collision>
  </link>
  <joint name="caster_wheel_joint" type="continuous">
    <parent link="caster_fork_link"/>
    <child link="caster_wheel_link"/>
    <origin xyz="-0.04 0 -0.06" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>
