# A 30-step radio blackout mid-mission (steps 60-89: nothing is delivered). Check: every target
# is still delivered, each once, on every seed. Ideal perception, as in the kill preset.
name: blackout
description: A 30-step radio blackout mid-mission (steps 60-89), semantic, ideal perception
world: warehouse
base: {run.robots: 4, perception.mode: ideal, faults.blackout_start: 60, faults.blackout_end: 89}
grid:
  mode: [semantic]
seeds: [0, 1, 2, 3, 4]
