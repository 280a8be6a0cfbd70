<?xml version="1.0"?>
<!-- Differential-drive robot of primitive shapes (cheap to render). Base origin at the wheel
     axle, so spawn it at z = wheel radius. Camera optical axis looks along +x, 0.4 m above ground.
     The wheels sit inside the body's radius (0.165 + 0.08 < 0.25 m), so only the frictionless
     body (see diffdrive.py) touches others: a wheel that stuck out caught a turning teammate's
     wheel and spun the robot against its odometry. -->
<robot name="diffbot">
  <material name="body"><color rgba="0.9 0.55 0.1 1"/></material>
  <material name="black"><color rgba="0.1 0.1 0.1 1"/></material>
  <link name="base_link">
    <inertial><origin xyz="0 0 0.08"/><mass value="10.0"/><inertia ixx="0.18325" iyy="0.18325" izz="0.31250" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.08"/><geometry><cylinder radius="0.25" length="0.18"/></geometry><material name="body"/></visual>
    <collision><origin xyz="0 0 0.08"/><geometry><cylinder radius="0.25" length="0.18"/></geometry></collision>
  </link>
  <link name="left_wheel">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.00087" iyy="0.00087" izz="0.00160" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.08" length="0.04"/></geometry><material name="black"/></visual>
    <collision><geometry><sphere radius="0.08"/></geometry></collision>
  </link>
  <joint name="left_wheel_joint" type="continuous">
    <parent link="base_link"/><child link="left_wheel"/>
    <origin xyz="0 0.165 0"/><axis xyz="0 1 0"/>
    <limit effort="40" velocity="30"/>
  </joint>
  <link name="right_wheel">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.00087" iyy="0.00087" izz="0.00160" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.08" length="0.04"/></geometry><material name="black"/></visual>
    <collision><geometry><sphere radius="0.08"/></geometry></collision>
  </link>
  <joint name="right_wheel_joint" type="continuous">
    <parent link="base_link"/><child link="right_wheel"/>
    <origin xyz="0 -0.165 0"/><axis xyz="0 1 0"/>
    <limit effort="40" velocity="30"/>
  </joint>
  <link name="front_caster">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="0.00010" iyy="0.00010" izz="0.00010" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><sphere radius="0.04"/></geometry><material name="black"/></visual>
    <collision><geometry><sphere radius="0.04"/></geometry></collision>
  </link>
  <joint name="front_caster_joint" type="fixed">
    <parent link="base_link"/><child link="front_caster"/><origin xyz="0.18 0 -0.035"/>
  </joint>
  <link name="rear_caster">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="0.00010" iyy="0.00010" izz="0.00010" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><sphere radius="0.04"/></geometry><material name="black"/></visual>
    <collision><geometry><sphere radius="0.04"/></geometry></collision>
  </link>
  <joint name="rear_caster_joint" type="fixed">
    <parent link="base_link"/><child link="rear_caster"/><origin xyz="-0.18 0 -0.035"/>
  </joint>
  <link name="camera_mast">
    <inertial><origin xyz="0 0 0"/><mass value="0.2"/><inertia ixx="0.00050" iyy="0.00050" izz="0.00010" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.15"/></geometry><material name="black"/></visual>
  </link>
  <joint name="mast_joint" type="fixed">
    <parent link="base_link"/><child link="camera_mast"/><origin xyz="0.2 0 0.245"/>
  </joint>
  <link name="camera_link"><inertial><origin xyz="0 0 0"/><mass value="0.01"/><inertia ixx="0.00001" iyy="0.00001" izz="0.00001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="camera_joint" type="fixed">
    <parent link="base_link"/><child link="camera_link"/><origin xyz="0.22 0 0.32"/>
  </joint>
  <link name="payload"><inertial><origin xyz="0 0 0"/><mass value="0.01"/><inertia ixx="0.00001" iyy="0.00001" izz="0.00001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="payload_joint" type="fixed">
    <parent link="base_link"/><child link="payload"/><origin xyz="-0.05 0 0.3"/>
  </joint>
</robot>
