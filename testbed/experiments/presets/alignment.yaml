# Does cross-robot frame alignment pay off? Semantic mode at twice the nominal odometry and
# sensor noise, 4 robots, alignment on and off, the same seeds for both. Compare the scene
# metrics anchor_error_m, object_error_mission_m and max_duplicate_lifetime_steps (medians
# over seeds) between the two arms: `testbed report` on the sweep folder tabulates them.
# 300 steps: the scene is scored where it stands then, whether or not the mission is done.
# Any change moves every run (who goes where follows what each robot believes), so five
# seeds barely separate 10 % effects: add `--seeds 10` or more (docs/benchmarks.md).
name: alignment
description: Cross-robot frame alignment on vs off, semantic mode at twice nominal noise, 4 robots
world: warehouse
base: {mode: semantic, run.robots: 4, noise.scale: 2.0, run.max_steps: 300}
grid:
  scene.align: [true, false]
seeds: [0, 1, 2, 3, 4]
