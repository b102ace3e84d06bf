<?xml version="1.0"?>
<!--
  Barrett WAM, 7 DOF, without hand: written for hsmm_drake from published numbers only
  (see the project notes shared/reference/wam-facts.md for the sources of every value).

  Kinematics:  Barrett DH parameters (WAM user's manual, Table 5) expressed as a URDF chain in
               which every joint turns about its link's local +z axis.
  Limits:      position limits of the manual's Table 6; effort and velocity limits derived from the
               motor data and transmission ratios (no official per-joint values exist).
  Inertials:   Barrett inertial specification AC-02, rotated into these link frames (COM in link
               axes, inertia about the COM in link axes).
  Actuators:   per-joint gear ratio and rotor inertia, so that Drake adds the reflected rotor
               inertia N^2 * Jm to the mass-matrix diagonal. The small J5-J6 cross term of the
               cable differential (5.6e-5 kg m^2) is not representable and is left out.
  Damping:     viscous motor friction reflected through the gear ratios.
  Geometry:    boxes, cylinders and spheres sized from the DH lengths and published envelopes.

  base_link sits on the mounting surface, on the J1 axis, z up. tool_plate is the frame of the
  tool flange, 0.06 m beyond the wrist centre along the last joint axis.
-->
<robot name="wam7" xmlns:drake="http://drake.mit.edu">

  <material name="wam_shell"><color rgba="0.82 0.82 0.82 1"/></material>
  <material name="wam_joint"><color rgba="0.35 0.35 0.37 1"/></material>
  <material name="wam_base"><color rgba="0.25 0.25 0.27 1"/></material>

  <!-- ============================== links ============================== -->

  <link name="base_link">
    <!-- Welded in every scene; mass from AC-02, COM and box inertia approximate. -->
    <inertial>
      <origin xyz="-0.02 0 0.08" rpy="0 0 0"/>
      <mass value="9.97059584"/>
      <inertia ixx="0.0864" iyy="0.1123" izz="0.1728" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="base_box">
      <origin xyz="-0.04 0 0.08" rpy="0 0 0"/>
      <geometry><box size="0.36 0.28 0.16"/></geometry>
      <material name="wam_base"/>
    </visual>
    <collision name="base_box">
      <origin xyz="-0.04 0 0.08" rpy="0 0 0"/>
      <geometry><box size="0.36 0.28 0.16"/></geometry>
    </collision>
  </link>

  <link name="shoulder_yaw_link">
    <inertial>
      <origin xyz="-0.004434 -0.000665 -0.121890" rpy="0 0 0"/>
      <mass value="10.76768767"/>
      <inertia ixx="0.13488033" iyy="0.0904633" izz="0.11328369"
               ixy="-0.00012485" ixz="0.00213041" iyz="-0.00068555"/>
    </inertial>
    <visual name="housing">
      <origin xyz="0 0 -0.131" rpy="0 0 0"/>
      <geometry><box size="0.28 0.20 0.11"/></geometry>
      <material name="wam_shell"/>
    </visual>
    <visual name="ear_left">
      <origin xyz="0 0.1365 -0.048" rpy="0 0 0"/>
      <geometry><box size="0.178 0.075 0.276"/></geometry>
      <material name="wam_shell"/>
    </visual>
    <visual name="ear_right">
      <origin xyz="0 -0.1365 -0.048" rpy="0 0 0"/>
      <geometry><box size="0.178 0.075 0.276"/></geometry>
      <material name="wam_shell"/>
    </visual>
    <collision name="housing">
      <origin xyz="0 0 -0.131" rpy="0 0 0"/>
      <geometry><box size="0.28 0.20 0.11"/></geometry>
    </collision>
    <collision name="ear_left">
      <origin xyz="0 0.1365 -0.048" rpy="0 0 0"/>
      <geometry><box size="0.178 0.075 0.276"/></geometry>
    </collision>
    <collision name="ear_right">
      <origin xyz="0 -0.1365 -0.048" rpy="0 0 0"/>
      <geometry><box size="0.178 0.075 0.276"/></geometry>
    </collision>
  </link>

  <link name="shoulder_pitch_link">
    <inertial>
      <origin xyz="-0.002370 -0.015421 0.031056" rpy="0 0 0"/>
      <mass value="3.87493756"/>
      <inertia ixx="0.02140958" iyy="0.01558906" izz="0.01377875"
               ixy="-0.00002461" ixz="0.00027172" iyz="0.0018192"/>
    </inertial>
    <!-- The drum lies on the J2 axis (local z); the neck rises along local -y. -->
    <visual name="drum">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.064" length="0.12"/></geometry>
      <material name="wam_joint"/>
    </visual>
    <visual name="neck">
      <origin xyz="0 -0.085 0" rpy="0 0 0"/>
      <geometry><box size="0.12 0.05 0.12"/></geometry>
      <material name="wam_shell"/>
    </visual>
    <collision name="drum">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.064" length="0.12"/></geometry>
    </collision>
    <collision name="neck">
      <origin xyz="0 -0.085 0" rpy="0 0 0"/>
      <geometry><box size="0.12 0.05 0.12"/></geometry>
    </collision>
  </link>

  <link name="upper_arm_link">
    <inertial>
      <origin xyz="0.006741 0.000033 0.342492" rpy="0 0 0"/>
      <mass value="1.80228141"/>
      <inertia ixx="0.05911077" iyy="0.05927043" izz="0.0032455"
               ixy="0.00000738" ixz="0.00249612" iyz="0.00001767"/>
    </inertial>
    <visual name="tube">
      <origin xyz="0 0 0.285" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0445" length="0.35"/></geometry>
      <material name="wam_shell"/>
    </visual>
    <visual name="elbow_housing">
      <origin xyz="0.020 0 0.52" rpy="0 0 0"/>
      <geometry><box size="0.13 0.096 0.14"/></geometry>
      <material name="wam_joint"/>
    </visual>
    <collision name="tube">
      <origin xyz="0 0 0.285" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0445" length="0.35"/></geometry>
    </collision>
    <collision name="elbow_housing">
      <origin xyz="0.020 0 0.52" rpy="0 0 0"/>
      <geometry><box size="0.13 0.096 0.14"/></geometry>
    </collision>
  </link>

  <link name="forearm_link">
    <!-- AC-02 forearm including the wrist base. -->
    <inertial>
      <origin xyz="-0.040015 -0.132717 -0.000229" rpy="0 0 0"/>
      <mass value="2.40016804"/>
      <inertia ixx="0.01491672" iyy="0.00294463" izz="0.01482922"
               ixy="0.00150604" ixz="0.00001741" iyz="0.00002109"/>
    </inertial>
    <visual name="elbow_block">
      <origin xyz="-0.018 0 0" rpy="0 0 0"/>
      <geometry><box size="0.14 0.12 0.072"/></geometry>
      <material name="wam_joint"/>
    </visual>
    <visual name="tube">
      <origin xyz="-0.045 -0.17 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.22"/></geometry>
      <material name="wam_shell"/>
    </visual>
    <collision name="elbow_block">
      <origin xyz="-0.018 0 0" rpy="0 0 0"/>
      <geometry><box size="0.14 0.12 0.072"/></geometry>
    </collision>
    <collision name="tube">
      <origin xyz="-0.045 -0.17 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.22"/></geometry>
    </collision>
  </link>

  <link name="wrist_yaw_link">
    <inertial>
      <origin xyz="0.000089 0.004358 -0.005112" rpy="0 0 0"/>
      <mass value="0.12376019"/>
      <inertia ixx="0.00005029" iyy="0.0000627" izz="0.00007582"
               ixy="-0.00000005" ixz="-0.0000002" iyz="0.00000359"/>
    </inertial>
    <visual name="ring">
      <origin xyz="0 0 -0.0015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0425" length="0.051"/></geometry>
      <material name="wam_joint"/>
    </visual>
    <collision name="ring">
      <origin xyz="0 0 -0.0015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0425" length="0.051"/></geometry>
    </collision>
  </link>

  <link name="wrist_pitch_link">
    <inertial>
      <origin xyz="-0.000123 -0.024683 -0.017032" rpy="0 0 0"/>
      <mass value="0.41797364"/>
      <inertia ixx="0.00055516" iyy="0.00045358" izz="0.00024367"
               ixy="0.00000074" ixz="0.00000061" iyz="0.0000459"/>
    </inertial>
    <!-- Local -y is the tool axis at q6 = 0. -->
    <visual name="knuckle">
      <origin xyz="0 -0.015 -0.0075" rpy="0 0 0"/>
      <geometry><box size="0.089 0.09 0.103"/></geometry>
      <material name="wam_shell"/>
    </visual>
    <collision name="knuckle">
      <origin xyz="0 -0.015 -0.0075" rpy="0 0 0"/>
      <geometry><box size="0.089 0.09 0.103"/></geometry>
    </collision>
  </link>

  <link name="wrist_palm_link">
    <inertial>
      <origin xyz="-0.000080 0.000163 0.056764" rpy="0 0 0"/>
      <mass value="0.06864753"/>
      <inertia ixx="0.00003773" iyy="0.00003806" izz="0.00007408"
               ixy="-0.00000019" ixz="0" iyz="0"/>
    </inertial>
    <visual name="flange">
      <origin xyz="0 0 0.0565" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0445" length="0.017"/></geometry>
      <material name="wam_joint"/>
    </visual>
    <collision name="flange">
      <origin xyz="0 0 0.0565" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0445" length="0.017"/></geometry>
    </collision>
  </link>

  <!-- Massless frame of the tool flange; tools are welded here. -->
  <link name="tool_plate"/>

  <!-- ============================== joints ============================== -->

  <joint name="wam_joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_yaw_link"/>
    <origin xyz="0 0 0.346" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="60" velocity="2.0"/>
    <dynamics damping="1.27" friction="0"/>
  </joint>

  <joint name="wam_joint_2" type="revolute">
    <parent link="shoulder_yaw_link"/>
    <child link="shoulder_pitch_link"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" effort="80" velocity="2.0"/>
    <dynamics damping="1.15" friction="0"/>
  </joint>

  <joint name="wam_joint_3" type="revolute">
    <parent link="shoulder_pitch_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="50" velocity="2.0"/>
    <dynamics damping="0.41" friction="0"/>
  </joint>

  <joint name="wam_joint_4" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="0.045 0 0.55" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.9" upper="3.1" effort="25" velocity="2.0"/>
    <dynamics damping="0.23" friction="0"/>
  </joint>

  <joint name="wam_joint_5" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_yaw_link"/>
    <origin xyz="-0.045 -0.3 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.76" upper="1.24" effort="6.5" velocity="4.0"/>
    <dynamics damping="0.016" friction="0"/>
  </joint>

  <joint name="wam_joint_6" type="revolute">
    <parent link="wrist_yaw_link"/>
    <child link="wrist_pitch_link"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6" upper="1.6" effort="6.5" velocity="4.0"/>
    <dynamics damping="0.016" friction="0"/>
  </joint>

  <joint name="wam_joint_7" type="revolute">
    <parent link="wrist_pitch_link"/>
    <child link="wrist_palm_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="1.3" velocity="4.0"/>
    <dynamics damping="0.0027" friction="0"/>
  </joint>

  <joint name="tool_plate_joint" type="fixed">
    <parent link="wrist_palm_link"/>
    <child link="tool_plate"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
  </joint>

  <!-- ============================ actuators ============================= -->
  <!-- Rotor inertia Jm of each motor and the joint's gear ratio N (reflected = N^2 Jm). -->

  <transmission name="wam_transmission_1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wam_joint_1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="wam_motor_1">
      <drake:rotor_inertia value="1.1631e-4"/>
      <drake:gear_ratio value="42"/>
    </actuator>
  </transmission>
  <transmission name="wam_transmission_2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wam_joint_2"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="wam_motor_2">
      <drake:rotor_inertia value="2.3662e-4"/>
      <drake:gear_ratio value="28.25"/>
    </actuator>
  </transmission>
  <transmission name="wam_transmission_3">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wam_joint_3"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="wam_motor_3">
      <drake:rotor_inertia value="2.3662e-4"/>
      <drake:gear_ratio value="16.8155"/>
    </actuator>
  </transmission>
  <transmission name="wam_transmission_4">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wam_joint_4"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="wam_motor_4">
      <drake:rotor_inertia value="1.0686e-4"/>
      <drake:gear_ratio value="18"/>
    </actuator>
  </transmission>
  <transmission name="wam_transmission_5">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wam_joint_5"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="wam_motor_5">
      <drake:rotor_inertia value="3.430e-5"/>
      <drake:gear_ratio value="9.7"/>
    </actuator>
  </transmission>
  <transmission name="wam_transmission_6">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wam_joint_6"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="wam_motor_6">
      <drake:rotor_inertia value="3.430e-5"/>
      <drake:gear_ratio value="9.7"/>
    </actuator>
  </transmission>
  <transmission name="wam_transmission_7">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wam_joint_7"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="wam_motor_7">
      <drake:rotor_inertia value="1.42e-6"/>
      <drake:gear_ratio value="14.93"/>
    </actuator>
  </transmission>

  <!-- ===================== self-collision filtering ===================== -->
  <!-- The primitives of links two joints apart overlap; Drake already ignores
       bodies joined by a joint. -->
  <drake:collision_filter_group name="shoulder_group">
    <drake:member link="base_link"/>
    <drake:member link="shoulder_yaw_link"/>
    <drake:member link="shoulder_pitch_link"/>
    <drake:member link="upper_arm_link"/>
    <drake:ignored_collision_filter_group name="shoulder_group"/>
  </drake:collision_filter_group>
  <drake:collision_filter_group name="elbow_group">
    <drake:member link="upper_arm_link"/>
    <drake:member link="forearm_link"/>
    <drake:member link="wrist_yaw_link"/>
    <drake:ignored_collision_filter_group name="elbow_group"/>
  </drake:collision_filter_group>
  <drake:collision_filter_group name="wrist_group">
    <drake:member link="forearm_link"/>
    <drake:member link="wrist_yaw_link"/>
    <drake:member link="wrist_pitch_link"/>
    <drake:member link="wrist_palm_link"/>
    <drake:member link="tool_plate"/>
    <drake:ignored_collision_filter_group name="wrist_group"/>
  </drake:collision_filter_group>

</robot>
