"""A custom channel model: fixed-rate TDMA. Every step is cut into one slot per robot, each slot
carrying channel.bmax_bits / robots bits; a robot's packets beyond its own slot this step are
lost ("lost:slot"), whatever the other robots left unused. The rest of the channel (loss model,
latency, bit errors, blackouts) is the built-in one.

    testbed run warehouse --mode semantic --set channel.model=examples.tdma:Tdma
"""
from __future__ import annotations

import heapq

from testbed.comms.channel import Channel


class Tdma(Channel):
    def __init__(self, cfg, n_robots: int, rng, step_s: float, blackouts=()):
        super().__init__(cfg, n_robots, rng, step_s, blackouts=blackouts)
        self.slot_bits = cfg.bmax_bits // n_robots
        self.used: dict[int, int] = {}   # this step: bits each robot has put in its slot
        self.used_step = None
        self.slot_losses = 0

    def send(self, step: int, sender: int, packet: bytes, positions=None):
        if self.used_step != step:
            self.used_step, self.used = step, {}
        self.used[sender] = self.used.get(sender, 0) + 8 * len(packet)
        rec = super().send(step, sender, packet, positions)
        if self.used[sender] > self.slot_bits:
            self._withdraw(rec)
        return rec

    def _withdraw(self, rec) -> None:
        """The packet did not fit the sender's slot: no receiver gets it."""
        self._pending = [e for e in self._pending if e[1] != rec.pid]
        heapq.heapify(self._pending)
        for r, why in rec.outcome.items():
            self.stats[why] -= 1
            rec.outcome[r] = "lost:slot"
            self.stats["lost:slot"] += 1
        self.slot_losses += 1
