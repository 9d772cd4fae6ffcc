<?xml version="1.0"?>
<!--
  The 3-DOF arm of Wang, Liu & Chen (2010), Sec. IV, with its eye-in-hand camera.

  From the paper:
    - link 1 inertia about the vertical axis: 0.005 kg m^2
    - link 2: mass 0.167 kg, length 0.145 m;  link 3: mass 0.100 kg, length 0.1285 m
    - camera at the tip, looking along link 3

  Not in the paper, chosen here (and why):
    - kinematic layout: joint 1 vertical (z, yaw), joints 2 and 3 horizontal (y, pitch), links 2
      and 3 along +x at q = 0; joint 2 sits 0.05 m above joint 1, joint 1 0.10 m above the base.
      This is the usual layout of such an arm and what the photo (Fig. 2) suggests.
    - link 1 mass 0.2 kg, Ixx = Iyy = 0.0025 kg m^2 (half of Izz: the least that satisfies the
      triangle inequality Ixx + Iyy >= Izz of a physical body, which PyBullet enforces; link 1
      only turns about z, so they do not enter the dynamics); links 2 and 3 as uniform thin rods (I = m L^2 / 12 about their
      centre, COM at half length); small axial inertias. Gives the paper's masses and lengths.
    - camera body 0.02 kg at the tip of link 3 (a small board camera; the paper's link-3 mass
      is taken to exclude it). Its frame camera_optical_frame is the ROS optical convention:
      +z forward (along link 3), +x right, +y down.
    - geared motors: the paper's links are so light (H ~ 1e-3 kg m^2 at joint 3) that a 100 Hz
      torque loop needs the reflected rotor inertia a real geared arm has. Each joint has a
      <transmission> with mechanicalReduction N = 100 and rotorInertia J_r = 1e-6 kg m^2,
      i.e. an armature J_r N^2 = 0.01 kg m^2 on the joint (the vtrack model reads it; URDF
      parsers that do not know rotorInertia ignore it).
    - viscous friction 0.02 N m s/rad per joint (<dynamics damping>), no Coulomb friction.
    - effort limits 1.0 / 2.0 / 1.0 N m (gravity at joint 2 with the arm stretched out is about
      0.38 N m), velocity limits 4 rad/s; joint 2 and 3 ranges keep the camera off the base.
-->
<robot name="arm3dof">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05"/>
      <mass value="1.0"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05"/>
      <geometry><cylinder radius="0.04" length="0.1"/></geometry>
      <material name="dark"><color rgba="0.2 0.2 0.22 1"/></material>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="1.0" velocity="4.0"/>
    <dynamics damping="0.02" friction="0.0"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.025"/>
      <mass value="0.2"/>
      <inertia ixx="0.0025" ixy="0" ixz="0" iyy="0.0025" iyz="0" izz="0.005"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.025"/>
      <geometry><cylinder radius="0.03" length="0.05"/></geometry>
      <material name="grey"><color rgba="0.6 0.6 0.62 1"/></material>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.6" upper="1.6" effort="2.0" velocity="4.0"/>
    <dynamics damping="0.02" friction="0.0"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.0725 0 0"/>
      <mass value="0.167"/>
      <inertia ixx="0.00001" ixy="0" ixz="0" iyy="0.0002926" iyz="0" izz="0.0002926"/>
    </inertial>
    <visual>
      <origin xyz="0.0725 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.012" length="0.145"/></geometry>
      <material name="grey"><color rgba="0.6 0.6 0.62 1"/></material>
    </visual>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.145 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.4" upper="2.4" effort="1.0" velocity="4.0"/>
    <dynamics damping="0.02" friction="0.0"/>
  </joint>

  <link name="link3">
    <inertial>
      <origin xyz="0.06425 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.000005" ixy="0" ixz="0" iyy="0.0001376" iyz="0" izz="0.0001376"/>
    </inertial>
    <visual>
      <origin xyz="0.06425 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.01" length="0.1285"/></geometry>
      <material name="grey"><color rgba="0.6 0.6 0.62 1"/></material>
    </visual>
  </link>

  <!-- optical frame: z along link 3 (x), x right (-y of link 3), y down (-z of link 3) -->
  <joint name="camera_joint" type="fixed">
    <parent link="link3"/>
    <child link="camera_optical_frame"/>
    <origin xyz="0.1285 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>

  <link name="camera_optical_frame">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="0.000002" ixy="0" ixz="0" iyy="0.000002" iyz="0" izz="0.000002"/>
    </inertial>
    <visual>
      <geometry><box size="0.02 0.02 0.02"/></geometry>
      <material name="dark"><color rgba="0.2 0.2 0.22 1"/></material>
    </visual>
  </link>

  <transmission name="trans1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint1"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor1"><mechanicalReduction>100</mechanicalReduction><rotorInertia>1e-6</rotorInertia></actuator>
  </transmission>
  <transmission name="trans2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint2"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor2"><mechanicalReduction>100</mechanicalReduction><rotorInertia>1e-6</rotorInertia></actuator>
  </transmission>
  <transmission name="trans3">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint3"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor3"><mechanicalReduction>100</mechanicalReduction><rotorInertia>1e-6</rotorInertia></actuator>
  </transmission>
</robot>
