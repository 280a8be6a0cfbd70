"""Every packet of an episode, per receiver, written beside the trace as packets.parquet.

One row per packet on the air and receiver: `step` it went on the air, `queued` the step its
message was handed to the scheduler (so `step - queued` is the time it waited in the queue),
`sender`, `receiver`, `pid` (the channel's packet number), `kind` (semantic, claim, status,
heartbeat, raw), `fragment`, `bits`, `due` (the step it arrives, latency included) and
`outcome`: delivered, corrupted (arrived with flipped bits; the receiver's CRC rejects it),
lost:loss, lost:burst, lost:range or lost:blackout. A message the scheduler dropped before it
went out (tail-drop, superseded, overflow) is one row with receiver -1, pid -1, due -1, `step`
the step of the drop and outcome dropped:<why>.

Streamed like the trace (testbed/trace.py): with a path the rows leave memory in row groups and
the file is renamed into place at the end. The metrics it feeds are kept as counts, so they
cover every row whether it is still in memory or not:
- comm_latency_steps: per kind, the median of due - queued over the copies delivered;
- comm_dropped: messages dropped at the queue, by reason;
- comm_lost: packet copies lost on the channel, by reason (corrupted ones included).
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from testbed import tables
from testbed.trace import Trace


@dataclass(frozen=True)
class Posted:
    """What the radio hands the scheduler as a message's tag: the caller's tag, the message's
    bits by section, its kind and the step it was queued at."""
    tag: object
    sections: dict
    nbytes: int
    kind: str
    queued: int


class PacketLog:
    def __init__(self, path: Path | None = None):
        self.rows = Trace(path, schema=tables.PACKETS, name="packets")
        self.latency: Counter = Counter()     # (kind, due - queued) -> delivered copies
        self.dropped: Counter = Counter()     # why -> messages
        self.lost: Counter = Counter()        # outcome -> packet copies

    def sent(self, posted: Posted, rec) -> None:
        """A packet on the air (a channel PacketRecord, with its outcome per receiver)."""
        for receiver, outcome in rec.outcome.items():      # the channel fills it in receiver order
            self.rows.add(step=rec.step, queued=posted.queued, sender=rec.sender, receiver=receiver,
                          pid=rec.pid, kind=posted.kind, fragment=rec.fragment, bits=rec.bits,
                          due=rec.due_step, outcome=outcome)
            if outcome == "delivered":
                self.latency[(posted.kind, rec.due_step - posted.queued)] += 1
            else:
                self.lost[outcome] += 1

    def drop(self, step: int, robot: int, posted: Posted, why: str) -> None:
        self.rows.add(step=step, queued=posted.queued, sender=robot, receiver=-1, pid=-1,
                      kind=posted.kind, fragment=False, bits=8 * posted.nbytes, due=-1,
                      outcome=f"dropped:{why}")
        self.dropped[why] += 1

    def end_step(self) -> None:
        self.rows.end_step()

    def write(self, path: Path) -> None:
        self.rows.write(path)

    def metrics(self) -> dict:
        kinds = sorted({k for k, _ in self.latency})
        return {"comm_latency_steps": {k: _median(self.latency, k) for k in kinds},
                "comm_dropped": dict(sorted(self.dropped.items())),
                "comm_lost": dict(sorted(self.lost.items()))}


def _median(hist: Counter, kind: str) -> float:
    """Median of the latencies counted for kind (a histogram of whole steps)."""
    pairs = sorted((d, n) for (k, d), n in hist.items() if k == kind)
    values = np.array([d for d, _ in pairs], dtype=float)
    counts = np.array([n for _, n in pairs])
    cum, total = np.cumsum(counts), counts.sum()
    lo = values[np.searchsorted(cum, (total + 1) // 2)]       # the two middle values
    hi = values[np.searchsorted(cum, total // 2 + 1)]
    return float((lo + hi) / 2)
