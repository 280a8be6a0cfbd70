# Semantic mode at 30% Bernoulli packet loss: every target should still be delivered on every
# seed. Ideal perception, so that what is measured is the protocol, not localization.
name: loss30
description: Semantic mode at 30 % Bernoulli packet loss, ideal perception
world: warehouse
base: {run.robots: 4, perception.mode: ideal, channel.loss_model: bernoulli, channel.loss: 0.3}
grid:
  mode: [semantic]
seeds: [0, 1, 2, 3, 4]
