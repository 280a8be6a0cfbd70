# Sensitivity to pose and sensor noise: every odometry and sensor noise term scaled together
# (0 = noise-free sensors, 1 = the configured model, 4 = four times worse).
name: pose-noise
description: Sensitivity to pose and sensor noise (all terms scaled 0-4x), semantic vs raw, 4 robots
world: warehouse
base: {run.robots: 4}
grid:
  noise.scale: [0, 0.5, 1, 2, 4]
  mode: [semantic, raw]
seeds: 5
