# pybullet_data's r2d2: it drives along its base's +y with its wheel joints' axes reversed
# (base_yaw_offset and both signs); its "left" legs are on the left of that heading
robot:
  urdf: r2d2.urdf
  left_wheels: [left_front_wheel_joint, left_back_wheel_joint]
  right_wheels: [right_front_wheel_joint, right_back_wheel_joint]
  base_yaw_offset: 1.5708
  left_sign: -1
  right_sign: -1
  wheel_radius: 0.035
  track: 0.44
  base_z: 0.437
  radius: 0.35
  camera_link: none
  camera_x: 0.25
  camera_height: 0.6
