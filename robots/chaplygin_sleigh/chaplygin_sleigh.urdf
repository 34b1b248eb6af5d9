<?xml version="1.0"?>
<!--
  The Chaplygin sleigh: a rigid plate on the ground plane resting on a knife edge (the blade),
  which cannot slide sideways, with its centre of mass a = 0.35 m ahead of the blade.

  Loaded with a planar root joint ("root_joint", nq = 4, nv = 3, a Lie group): the root frame
  is the plate's centre ("body" link origin); the root twist v = [vx, vy, w] is expressed in
  that body frame at that point.
    blade    frame 0.25 m behind the centre on the body x axis (fixed joint "blade_joint");
             the scene's skate contact acts there, blade direction = body x
    CoM      0.10 m ahead of the centre, i.e. a = 0.35 m ahead of the blade
    mass     m = 2 kg, moment of inertia about the vertical through the CoM I = 0.08 kg m^2,
             so J = I + m a^2 = 0.325 kg m^2 about the blade point
  The blade's forward speed is vx (the same at every point of the body x axis) and its
  sideways speed is vy - 0.25 w, which the skate constraint keeps at zero.
-->
<robot name="chaplygin_sleigh">
  <link name="body">
    <inertial>
      <origin xyz="0.10 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.08"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.8 0.4 0.04"/></geometry>
      <material name="plate"><color rgba="0.2 0.45 0.8 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.10 0 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="com"><color rgba="0.95 0.55 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.8 0.4 0.04"/></geometry>
    </collision>
  </link>
  <link name="blade">
    <visual>
      <origin xyz="0 0 0.005" rpy="0 0 0"/>
      <geometry><box size="0.2 0.01 0.01"/></geometry>
      <material name="steel"><color rgba="0.7 0.7 0.72 1"/></material>
    </visual>
  </link>
  <joint name="blade_joint" type="fixed">
    <parent link="body"/>
    <child link="blade"/>
    <origin xyz="-0.25 0 0" rpy="0 0 0"/>
  </joint>
</robot>
