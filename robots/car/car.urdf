<?xml version="1.0"?>
<!--
  A car with Ackermann steering: four wheels, rear axle driven, each front wheel on its own
  steering joint about the vertical.

  With a planar root joint the model's base frame lies on the ground z = 0 under the middle of
  the rear axle, x forward, y to the left. Wheelbase L = 1.0, track w = 0.6, wheel radius 0.15
  (centres at height 0.15, so every wheel touches z = 0):
    rear_left_wheel_joint / rear_right_wheel_joint     (0, +-0.3, 0.15), axle along y
    steering_left_joint / steering_right_joint          (1.0, +-0.3, 0.15), about z (kingpin
                                                        through the wheel centre)
    front_left_wheel_joint / front_right_wheel_joint    on the knuckles, axle along y
  Ackermann condition (turn of radius R about a centre on the rear axle line, y = R):
    tan(delta_left) = L / (R - w/2),  tan(delta_right) = L / (R + w/2).
  Any other pair of steering angles (except both zero) leaves no velocity but v = 0.
-->
<robot name="car">
  <link name="base_footprint"/>
  <link name="body">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="60.0"/>
      <!-- solid box 1.6 x 0.5 x 0.25 -->
      <inertia ixx="1.5625" ixy="0" ixz="0" iyy="13.112500000000002" iyz="0" izz="14.050000000000002"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="1.6 0.5 0.25"/></geometry>
      <material name="paint"><color rgba="0.8 0.2 0.15 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="1.6 0.5 0.25"/></geometry>
    </collision>
  </link>
  <joint name="body_joint" type="fixed">
    <parent link="base_footprint"/>
    <child link="body"/>
    <origin xyz="0.5 0 0.35" rpy="0 0 0"/>
  </joint>
  <link name="rear_left_wheel_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <!-- solid cylinder r = 0.15, length 0.08, axis y -->
      <inertia ixx="0.012316666666666667" ixy="0" ixz="0" iyy="0.0225" iyz="0" izz="0.012316666666666667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.08"/></geometry>
      <material name="tyre"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.08"/></geometry>
    </collision>
  </link>
  <joint name="rear_left_wheel_joint" type="continuous">
    <parent link="base_footprint"/>
    <child link="rear_left_wheel_link"/>
    <origin xyz="0 0.3 0.15" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="rear_right_wheel_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <!-- solid cylinder r = 0.15, length 0.08, axis y -->
      <inertia ixx="0.012316666666666667" ixy="0" ixz="0" iyy="0.0225" iyz="0" izz="0.012316666666666667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.08"/></geometry>
      <material name="tyre"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.08"/></geometry>
    </collision>
  </link>
  <joint name="rear_right_wheel_joint" type="continuous">
    <parent link="base_footprint"/>
    <child link="rear_right_wheel_link"/>
    <origin xyz="0 -0.3 0.15" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="knuckle_left_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="steering_left_joint" type="revolute">
    <parent link="base_footprint"/>
    <child link="knuckle_left_link"/>
    <origin xyz="1.0 0.3 0.15" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.7" upper="0.7" effort="100" velocity="5"/>
  </joint>
  <link name="front_left_wheel_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <!-- solid cylinder r = 0.15, length 0.08, axis y -->
      <inertia ixx="0.012316666666666667" ixy="0" ixz="0" iyy="0.0225" iyz="0" izz="0.012316666666666667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.08"/></geometry>
      <material name="tyre"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.08"/></geometry>
    </collision>
  </link>
  <joint name="front_left_wheel_joint" type="continuous">
    <parent link="knuckle_left_link"/>
    <child link="front_left_wheel_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="knuckle_right_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="steering_right_joint" type="revolute">
    <parent link="base_footprint"/>
    <child link="knuckle_right_link"/>
    <origin xyz="1.0 -0.3 0.15" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.7" upper="0.7" effort="100" velocity="5"/>
  </joint>
  <link name="front_right_wheel_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <!-- solid cylinder r = 0.15, length 0.08, axis y -->
      <inertia ixx="0.012316666666666667" ixy="0" ixz="0" iyy="0.0225" iyz="0" izz="0.012316666666666667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.08"/></geometry>
      <material name="tyre"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.08"/></geometry>
    </collision>
  </link>
  <joint name="front_right_wheel_joint" type="continuous">
    <parent link="knuckle_right_link"/>
    <child link="front_right_wheel_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>
