# pybullet_data's Clearpath Husky (skid-steer, four driven wheels); use with --config
robot:
  urdf: husky/husky.urdf
  left_wheels: [front_left_wheel, rear_left_wheel]
  right_wheels: [front_right_wheel, rear_right_wheel]
  wheel_radius: 0.1651
  track: 0.555
  radius: 0.45
  camera_link: none
  camera_x: 0.5
  camera_height: 0.5
  payload_z: 0.25
  max_speed: 0.8
  wheel_force: 60
  reach_m: 0.9
