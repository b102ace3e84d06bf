<?xml version="1.0"?>
<!--
  A plain work table for hsmm_drake scenes: 1.4 m x 0.8 m top, surface 0.75 m above the floor.
  The model frame is on the floor below the centre of the top. "wam_mount" marks where the WAM
  base is bolted: on the surface, 0.5 m from the centre towards -x.
-->
<robot name="table">
  <material name="table_wood"><color rgba="0.62 0.48 0.33 1"/></material>
  <material name="table_leg"><color rgba="0.3 0.3 0.3 1"/></material>

  <link name="table">
    <inertial>
      <origin xyz="0 0 0.6" rpy="0 0 0"/>
      <mass value="30"/>
      <inertia ixx="2.0" iyy="5.0" izz="6.0" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="top">
      <origin xyz="0 0 0.73" rpy="0 0 0"/>
      <geometry><box size="1.4 0.8 0.04"/></geometry>
      <material name="table_wood"/>
    </visual>
    <collision name="top">
      <origin xyz="0 0 0.73" rpy="0 0 0"/>
      <geometry><box size="1.4 0.8 0.04"/></geometry>
    </collision>
    <visual name="leg_1">
      <origin xyz="0.65 0.35 0.355" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
      <material name="table_leg"/>
    </visual>
    <visual name="leg_2">
      <origin xyz="-0.65 0.35 0.355" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
      <material name="table_leg"/>
    </visual>
    <visual name="leg_3">
      <origin xyz="0.65 -0.35 0.355" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
      <material name="table_leg"/>
    </visual>
    <visual name="leg_4">
      <origin xyz="-0.65 -0.35 0.355" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.71"/></geometry>
      <material name="table_leg"/>
    </visual>
  </link>

  <link name="wam_mount"/>
  <joint name="wam_mount_joint" type="fixed">
    <parent link="table"/>
    <child link="wam_mount"/>
    <origin xyz="-0.5 0 0.75" rpy="0 0 0"/>
  </joint>
</robot>
