<?xml version="1.0"?>
<!-- The depot marker: a 1 m x 1 m floor plate with no collision; scaled to the depot size. -->
<robot name="depot">
  <link name="plate">
    <inertial><mass value="0"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.002"/><geometry><box size="1 1 0.004"/></geometry><material name="d"><color rgba="0.2 0.8 0.3 1"/></material></visual>
  </link>
</robot>
