# The paper's headline comparison (Xue et al.): warehouse, 4 and 6 robots, semantic vs raw.
# Used by `testbed reproduce`; each seed gives both modes the same world.
name: paper
description: The paper's comparison on the warehouse, 4 and 6 robots, semantic vs raw
world: warehouse
grid:
  robots: [4, 6]
  mode: [semantic, raw]
seeds: [0, 1, 2, 3, 4]
