<?xml version="1.0" ?>
<robot name="quadmanip">
  <link name="base_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.6"/>
      <inertia ixx="0.0025" ixy="0.0" ixz="0.0" iyy="0.0025" iyz="0.0" izz="0.0045"/>
    </inertial>
    <visual name="hector_body">
      <geometry>
        <mesh filename="package://example-robot-data/robots/hector_description/meshes/quadrotor/quadrotor_base.dae" scale="0.5 0.5 0.5"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </visual>
    <collision name="base_box">
      <geometry>
        <box size="0.3102 0.3102 0.05"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="arm_link1">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.03"/>
      <inertia ixx="2.7e-06" ixy="0.0" ixz="0.0" iyy="2.7e-06" iyz="0.0" izz="2.7e-06"/>
    </inertial>
    <visual name="yaw_servo">
      <geometry>
        <sphere radius="0.015"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="grey">
        <color rgba="0.55 0.55 0.6 1.0"/>
      </material>
    </visual>
    <collision name="yaw_servo">
      <geometry>
        <sphere radius="0.015"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="arm_link2">
    <inertial>
      <origin xyz="0.0 0.0 -0.035" rpy="0.0 -0.0 0.0"/>
      <mass value="0.03"/>
      <inertia ixx="1.252e-05" ixy="0.0" ixz="0.0" iyy="1.252e-05" iyz="0.0" izz="5.4e-07"/>
    </inertial>
    <visual name="arm_link2_rod">
      <geometry>
        <cylinder radius="0.006" length="0.07"/>
      </geometry>
      <origin xyz="0.0 0.0 -0.035" rpy="0.0 -0.0 0.0"/>
      <material name="orange">
        <color rgba="0.95 0.5 0.1 1.0"/>
      </material>
    </visual>
    <collision name="arm_link2_rod">
      <geometry>
        <cylinder radius="0.006" length="0.07"/>
      </geometry>
      <origin xyz="0.0 0.0 -0.035" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="arm_link3">
    <inertial>
      <origin xyz="0.0 0.0 -0.025" rpy="0.0 -0.0 0.0"/>
      <mass value="0.02"/>
      <inertia ixx="4.346666666666668e-06" ixy="0.0" ixz="0.0" iyy="4.346666666666668e-06" iyz="0.0" izz="3.6e-07"/>
    </inertial>
    <visual name="arm_link3_rod">
      <geometry>
        <cylinder radius="0.006" length="0.05"/>
      </geometry>
      <origin xyz="0.0 0.0 -0.025" rpy="0.0 -0.0 0.0"/>
      <material name="orange">
        <color rgba="0.95 0.5 0.1 1.0"/>
      </material>
    </visual>
    <collision name="arm_link3_rod">
      <geometry>
        <cylinder radius="0.006" length="0.05"/>
      </geometry>
      <origin xyz="0.0 0.0 -0.025" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="end_effector"/>
  <link name="load">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.11"/>
      <inertia ixx="9.9e-06" ixy="0.0" ixz="0.0" iyy="9.9e-06" iyz="0.0" izz="9.9e-06"/>
    </inertial>
    <visual name="load_sphere">
      <geometry>
        <sphere radius="0.015"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="blue">
        <color rgba="0.15 0.35 0.85 1.0"/>
      </material>
    </visual>
    <collision name="load_sphere">
      <geometry>
        <sphere radius="0.015"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="foot_1">
    <visual name="foot_1_leg">
      <geometry>
        <cylinder radius="0.004" length="0.17"/>
      </geometry>
      <origin xyz="0.0 0.0 0.085" rpy="0.0 -0.0 0.0"/>
      <material name="black">
        <color rgba="0.15 0.15 0.15 1.0"/>
      </material>
    </visual>
    <visual name="foot_1_foot">
      <geometry>
        <sphere radius="0.01"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="black">
        <color rgba="0.15 0.15 0.15 1.0"/>
      </material>
    </visual>
    <collision name="foot_1_foot">
      <geometry>
        <sphere radius="0.01"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="foot_2">
    <visual name="foot_2_leg">
      <geometry>
        <cylinder radius="0.004" length="0.17"/>
      </geometry>
      <origin xyz="0.0 0.0 0.085" rpy="0.0 -0.0 0.0"/>
      <material name="black">
        <color rgba="0.15 0.15 0.15 1.0"/>
      </material>
    </visual>
    <visual name="foot_2_foot">
      <geometry>
        <sphere radius="0.01"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="black">
        <color rgba="0.15 0.15 0.15 1.0"/>
      </material>
    </visual>
    <collision name="foot_2_foot">
      <geometry>
        <sphere radius="0.01"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="foot_3">
    <visual name="foot_3_leg">
      <geometry>
        <cylinder radius="0.004" length="0.17"/>
      </geometry>
      <origin xyz="0.0 0.0 0.085" rpy="0.0 -0.0 0.0"/>
      <material name="black">
        <color rgba="0.15 0.15 0.15 1.0"/>
      </material>
    </visual>
    <visual name="foot_3_foot">
      <geometry>
        <sphere radius="0.01"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="black">
        <color rgba="0.15 0.15 0.15 1.0"/>
      </material>
    </visual>
    <collision name="foot_3_foot">
      <geometry>
        <sphere radius="0.01"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="foot_4">
    <visual name="foot_4_leg">
      <geometry>
        <cylinder radius="0.004" length="0.17"/>
      </geometry>
      <origin xyz="0.0 0.0 0.085" rpy="0.0 -0.0 0.0"/>
      <material name="black">
        <color rgba="0.15 0.15 0.15 1.0"/>
      </material>
    </visual>
    <visual name="foot_4_foot">
      <geometry>
        <sphere radius="0.01"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="black">
        <color rgba="0.15 0.15 0.15 1.0"/>
      </material>
    </visual>
    <collision name="foot_4_foot">
      <geometry>
        <sphere radius="0.01"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="rotor_1"/>
  <link name="rotor_2"/>
  <link name="rotor_3"/>
  <link name="rotor_4"/>
  <joint name="arm_yaw" type="revolute">
    <parent link="base_link"/>
    <child link="arm_link1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="2.0" velocity="10.0" lower="-6.2832" upper="6.2832"/>
  </joint>
  <joint name="arm_shoulder" type="revolute">
    <parent link="arm_link1"/>
    <child link="arm_link2"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit effort="2.0" velocity="10.0" lower="-2.618" upper="2.618"/>
  </joint>
  <joint name="arm_elbow" type="revolute">
    <parent link="arm_link2"/>
    <child link="arm_link3"/>
    <origin xyz="0.0 0.0 -0.07" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit effort="2.0" velocity="10.0" lower="-2.618" upper="2.618"/>
  </joint>
  <joint name="end_effector_joint" type="fixed">
    <parent link="arm_link3"/>
    <child link="end_effector"/>
    <origin xyz="0.0 0.0 -0.05" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="load_joint" type="fixed">
    <parent link="end_effector"/>
    <child link="load"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="foot_1_joint" type="fixed">
    <parent link="base_link"/>
    <child link="foot_1"/>
    <origin xyz="-0.1 0.1 -0.17" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="foot_2_joint" type="fixed">
    <parent link="base_link"/>
    <child link="foot_2"/>
    <origin xyz="0.1 0.1 -0.17" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="foot_3_joint" type="fixed">
    <parent link="base_link"/>
    <child link="foot_3"/>
    <origin xyz="0.1 -0.1 -0.17" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="foot_4_joint" type="fixed">
    <parent link="base_link"/>
    <child link="foot_4"/>
    <origin xyz="-0.1 -0.1 -0.17" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="rotor_1_joint" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_1"/>
    <origin xyz="-0.141 0.0 0.0" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="rotor_2_joint" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_2"/>
    <origin xyz="0.0 0.141 0.0" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="rotor_3_joint" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_3"/>
    <origin xyz="0.141 0.0 0.0" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="rotor_4_joint" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_4"/>
    <origin xyz="0.0 -0.141 0.0" rpy="0.0 -0.0 0.0"/>
  </joint>
  <material name="grey">
    <color rgba="0.55 0.55 0.6 1.0"/>
  </material>
  <material name="orange">
    <color rgba="0.95 0.5 0.1 1.0"/>
  </material>
  <material name="blue">
    <color rgba="0.15 0.35 0.85 1.0"/>
  </material>
  <material name="black">
    <color rgba="0.15 0.15 0.15 1.0"/>
  </material>
</robot>
