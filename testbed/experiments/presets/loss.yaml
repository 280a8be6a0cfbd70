# Sensitivity to packet loss (Bernoulli loss probability per packet), 4 robots.
name: loss
description: Sensitivity to Bernoulli packet loss 0-50 %, semantic vs raw, 4 robots
world: warehouse
base: {run.robots: 4, channel.loss_model: bernoulli}
grid:
  channel.loss: [0, 0.1, 0.3, 0.5]
  mode: [semantic, raw]
seeds: 3
