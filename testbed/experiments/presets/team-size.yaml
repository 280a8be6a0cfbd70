# Scaling with team size: more robots share the same channel budget B_max.
name: team-size
world: warehouse
grid:
  robots: [2, 4, 6, 8]
  mode: [semantic, raw]
seeds: 3
