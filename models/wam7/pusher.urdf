<?xml version="1.0"?>
<!--
  Pusher tool for the WAM tool flange (hsmm_drake design, not a Barrett part): a plastic rod
  (r 0.015 m, 0.10 m long) ending in a ball (r 0.02 m). Density 1250 kg/m^3 gives 0.130 kg.
  The tool frame coincides with wam::tool_plate when welded; "tip" is the ball centre, the
  end-effector point of the scenes.
-->
<robot name="pusher" xmlns:drake="http://drake.mit.edu">
  <material name="pusher_rod"><color rgba="0.15 0.15 0.15 1"/></material>
  <material name="pusher_ball"><color rgba="0.85 0.25 0.15 1"/></material>

  <link name="pusher">
    <inertial>
      <!-- rod (0.0884 kg, centre z 0.05) + ball (0.0419 kg, centre z 0.12) about their joint COM -->
      <origin xyz="0 0 0.072513" rpy="0 0 0"/>
      <mass value="0.130245"/>
      <inertia ixx="0.00022454" iyy="0.00022454" izz="0.00001664" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="rod">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.015" length="0.10"/></geometry>
      <material name="pusher_rod"/>
    </visual>
    <visual name="ball">
      <origin xyz="0 0 0.12" rpy="0 0 0"/>
      <geometry><sphere radius="0.02"/></geometry>
      <material name="pusher_ball"/>
    </visual>
    <collision name="rod">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.015" length="0.10"/></geometry>
    </collision>
    <collision name="ball">
      <origin xyz="0 0 0.12" rpy="0 0 0"/>
      <geometry><sphere radius="0.02"/></geometry>
    </collision>
  </link>

  <link name="tip"/>
  <joint name="tip_joint" type="fixed">
    <parent link="pusher"/>
    <child link="tip"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/>
  </joint>
</robot>
