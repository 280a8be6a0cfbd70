# The bandwidth sweep on ns-3's 802.11b: the four DSSS rates instead of the built-in B_max,
# 6 robots, ideal perception (docs/ns3.md). At 1 Mbit/s six raw streams saturate the medium.
name: ns3-rates
description: ns-3 802.11b rates 1-11 Mbit/s (channel.backend ns3), semantic vs raw, 6 robots
world: warehouse
base: {run.robots: 6, channel.backend: ns3, perception.mode: ideal}
grid:
  channel.ns3_rate: [DsssRate1Mbps, DsssRate2Mbps, DsssRate5_5Mbps, DsssRate11Mbps]
  mode: [semantic, raw]
seeds: 3
