# Sensitivity to the aggregate channel capacity B_max (bits per step, all robots), 6 robots.
name: bandwidth
description: Sensitivity to the channel capacity B_max, semantic vs raw, 6 robots
world: warehouse
base: {run.robots: 6}
grid:
  channel.bmax_bits: [150000, 300000, 600000, 1200000]
  mode: [semantic, raw]
seeds: 3
