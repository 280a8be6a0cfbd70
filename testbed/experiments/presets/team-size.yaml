# Scaling with team size: more robots share the same channel budget B_max.
name: team-size
description: Scaling with team size 2-8 robots on one channel budget, semantic vs raw
world: warehouse
grid:
  robots: [2, 4, 6, 8]
  mode: [semantic, raw]
seeds: 3
