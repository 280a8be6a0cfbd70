<?xml version="1.0"?>
<!-- A target box; the episode sets its colour per label and may scale it. -->
<robot name="target">
  <link name="box">
    <inertial><mass value="1.0"/><inertia ixx="0.0104" iyy="0.0104" izz="0.0104" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><box size="0.25 0.25 0.25"/></geometry><material name="c"><color rgba="1 0 0 1"/></material></visual>
    <collision><geometry><box size="0.25 0.25 0.25"/></geometry></collision>
  </link>
</robot>
