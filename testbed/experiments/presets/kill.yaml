# Claims that survive a dead robot: robot 1 dies at the first step from step 40 on at which it
# holds a claim or a load (faults.kill_holding). Check: every target is still delivered, each
# once (targets_delivered == targets_total, completed), on every seed. Ideal perception, so
# that what is measured is the protocol (claim lapse, soft-state claims), not localization.
name: kill
description: Robot 1 dies while holding a claim or a load, semantic, ideal perception
world: warehouse
base: {run.robots: 4, perception.mode: ideal, faults.kill_robot: 1, faults.kill_step: 40,
       faults.kill_holding: true}
grid:
  mode: [semantic]
seeds: [0, 1, 2, 3, 4]
