"""How much of the paper's raw traffic ns-3's default channel carries: n static nodes 3 m apart,
each sending one raw RGB-D frame (136.6 kbit) a step, cut into ns3_mtu_bytes datagrams.

    python -m testbed.benchmarks.ns3_saturation [MTU ...]     # a table per MTU, 4 and 6 nodes
"""
from __future__ import annotations

import sys
from collections import Counter

import numpy as np

from testbed.comms.ns3_channel import Ns3Channel
from testbed.comms.settings import ChannelConfig

RAW_FRAME = 17075     # bytes of one raw frame: the 68 x 50 RGB-D payload and its header


def saturate(n_nodes: int, mtu: int | None = None, steps: int = 5, seed: int = 0):
    """Run the load; returns (channel, [(record, bytes)], delivered (receiver, sender, bytes))."""
    cfg = ChannelConfig(backend="ns3", **({"ns3_mtu_bytes": mtu} if mtu else {}))
    ch = Ns3Channel(cfg, n_nodes, np.random.default_rng(seed), 1.0)
    pos = np.array([[3.0 * i, 0.0] for i in range(n_nodes)])
    frames = -(-RAW_FRAME // cfg.ns3_mtu_bytes)
    sent, got = [], []
    for step in range(1, steps + 1):
        for r in range(n_nodes):
            for k in range(frames):       # a raw packet's prelude, then who, which and when
                packet = bytes([3, 5, 0, r, k % 256, step % 256]) + bytes(cfg.ns3_mtu_bytes - 6)
                sent.append((ch.send(step, r, packet, pos), packet))
        got += ch.deliver(step)
    got += ch.deliver(steps + 2)          # the last frames settle
    return ch, sent, got


def summary(sent) -> tuple[float, float, Counter]:
    """Delivered fraction of copies, the fraction delivered in the step sent, outcome counts."""
    outcomes = Counter(o for rec, _ in sent for o in rec.outcome.values())
    total = sum(outcomes.values())
    same = sum(o == "delivered" and rec.due_step == rec.step for rec, _ in sent for o in rec.outcome.values())
    return outcomes["delivered"] / total, same / total, outcomes


def main(argv: list[str]) -> None:
    bad = [a for a in argv if not a.isdigit() or not 64 <= int(a) <= 2260]
    if bad:
        print(f"ns3_saturation: MTU must be a whole number of bytes in 64..2260, got {bad[0]!r}", file=sys.stderr)
        sys.exit(2)
    print("| MTU [B] | nodes | frames/step/node | delivered | in the same step | losses |")
    print("|---|---|---|---|---|---|")
    for mtu in [int(a) for a in argv] or [ChannelConfig().ns3_mtu_bytes]:
        for n in (4, 6):
            _, sent, _ = saturate(n, mtu, steps=10)
            frac, same, outcomes = summary(sent)
            lost = ", ".join(f"{k.removeprefix('lost:')} {v}" for k, v in outcomes.most_common() if k != "delivered")
            print(f"| {mtu} | {n} | {-(-RAW_FRAME // mtu)} | {frac:.3f} | {same:.3f} | {lost} |", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
