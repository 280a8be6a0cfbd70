"""A custom channel model: fixed-rate TDMA. Each robot owns one slot of every step, carrying
channel.bmax_bits / robots bits; a robot's packets go out one after another in its own slots
only, so what exceeds its slot this step arrives in a later step, whatever the other robots
leave unused. Loss, bit errors and blackouts are the built-in channel's (a blackout is judged
at the packet's first slot).

    testbed run warehouse --mode raw --robots 6 --set channel.model=examples.tdma:Tdma
"""
from __future__ import annotations

import heapq
import math

from testbed.comms.channel import Channel


class Tdma(Channel):
    def __init__(self, cfg, n_robots: int, rng, step_s: float, blackouts=()):
        super().__init__(cfg, n_robots, rng, step_s, blackouts=blackouts)
        self.slot_bits = max(cfg.bmax_bits // n_robots, 1)
        self.free_at = [0.0] * n_robots   # in steps: when each robot's slots are free again
        self.deferred = 0                 # packets that waited for a later slot

    def send(self, step: int, sender: int, packet: bytes, positions=None):
        rec = super().send(step, sender, packet, positions)
        start = max(float(step), self.free_at[sender])
        self.free_at[sender] = start + 8 * len(packet) / self.slot_bits
        # step k's slots span [k, k + 1): a packet whose last bit goes out by k + 1 arrives in k
        due = max(rec.due_step, math.ceil(self.free_at[sender] - 1e-9) - 1)
        if due > rec.due_step:
            self.deferred += 1
            rec.due_step = due
            self._pending = [(due, *e[1:]) if e[1] == rec.pid else e for e in self._pending]
            heapq.heapify(self._pending)
        return rec
