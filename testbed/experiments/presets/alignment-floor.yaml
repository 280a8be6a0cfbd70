# The alignment preset's floor: the same runs with every odometry and gyro noise term at zero
# (the depth and RGB noise stay at twice nominal), so what pose error is left comes from
# KISS-ICP and the filter on noisy depth. The gap between the alignment preset's aligned arm
# and this one's is all that better cooperative localization could still win at 2x noise
# (docs/decisions/0007-alignment-shrink.md).
name: alignment-floor
description: The alignment preset with odometry and gyro noise at zero, the floor that better localization could reach
world: warehouse
base: {mode: semantic, run.robots: 4, noise.scale: 2.0, run.max_steps: 300,
       noise.alpha: [0, 0, 0, 0], noise.wheel_radius_std: 0, noise.track_std: 0,
       noise.slip_accel: 0, noise.slip_turn: 0, sensors.gyro.noise_density: 0,
       sensors.gyro.bias_std: 0, sensors.gyro.bias_walk: 0, sensors.gyro.scale_std: 0}
grid:
  scene.align: [true, false]
seeds: [0, 1, 2, 3, 4]
