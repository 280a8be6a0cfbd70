"""The shared budget: fit every robot's queued packets into B_max bits per step.

Priority mode (semantic): per robot, one FIFO queue per priority class,
    URGENT (E1 new targets, E3 status, claims) > MOVED (E2) > STRUCTURE (E4 edges/anchors,
    raw) > HEARTBEAT.
Classes are served in order; within a class robots take turns one packet at a time, the first
robot rotating each step (fairness). A packet that does not fit the budget left waits for the
next step, and blocks only its own robot's queue of that class; smaller packets of lower
classes may still use the leftover (work-conserving). Packets larger than the MTU (default
B_max / 8 bytes) are fragmented when queued, so every piece fits an empty step.

Overflow: a newer structural update (or heartbeat) from a robot supersedes its queued one that
has not started transmitting; with a queue bound, the oldest packets of the lowest classes go
first. URGENT packets (claims, statuses, new targets) are never dropped.

FIFO mode (raw baseline): one queue per robot, no priority and no superseding; claims and
statuses wait behind raw payloads. With a queue bound it drops at the tail, as a radio's
transmit buffer does: an arriving packet that does not fit is lost, whatever it carries.

Bits are 8 * len(packet): what crosses the channel.

Drops are counted in `stats` by reason; the latest DROP_LOG are kept in `dropped`, and
`drops_since(cursor)` hands a reader (a talker, every step) the ones it has not seen, so a
long episode's log stays bounded.
"""
from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass
from enum import IntEnum
from itertools import islice
from typing import Hashable, Iterable

from testbed.comms.codec import split_packet
from testbed.comms.settings import ChannelConfig

DROP_LOG = 4096   # drops remembered; readers must look at least this often


class Priority(IntEnum):
    URGENT = 0
    MOVED = 1
    STRUCTURE = 2
    HEARTBEAT = 3


_CLASS = {"E1": Priority.URGENT, "E3": Priority.URGENT, "claim": Priority.URGENT,
          "status": Priority.URGENT, "E2": Priority.MOVED, "E4": Priority.STRUCTURE,
          "raw": Priority.STRUCTURE, "HB": Priority.HEARTBEAT}


def priority_for(events: str | Priority | Iterable[str]) -> Priority:
    """The class of a message carrying these events: the most urgent one wins."""
    if isinstance(events, Priority):
        return events
    if isinstance(events, str):
        events = [events]
    unknown = [e for e in events if e not in _CLASS]
    if unknown:
        raise ValueError(f"unknown events {unknown}; expected some of {sorted(_CLASS)}")
    classes = [_CLASS[e] for e in events]
    if not classes:
        raise ValueError("a message needs at least one event")
    return min(classes)


@dataclass
class _Item:
    robot: int
    cls: Priority
    key: Hashable | None
    tag: object
    packets: list[bytes]
    next: int = 0                  # index of the next packet to send

    @property
    def started(self) -> bool:
        return self.next > 0

    @property
    def bits_left(self) -> int:
        return 8 * sum(len(p) for p in self.packets[self.next:])


class Scheduler:
    def __init__(self, bmax_bits: int, n_robots: int, mode: str = "priority", mtu_bytes: int = 0,
                 queue_bits: int = 0, key: bytes | None = None, hmac_bytes: int = 8):
        """key, hmac_bytes: what fragments are tagged with (the team key; None: untagged)."""
        if mode not in ("priority", "fifo"):
            raise ValueError(f"unknown scheduler mode {mode!r}")
        self.bmax_bits, self.n_robots, self.mode = bmax_bits, n_robots, mode
        self.max_bytes = min(mtu_bytes or bmax_bits // 8, bmax_bits // 8)
        self.queue_bits = queue_bits
        self._key, self._hmac_bytes = key, hmac_bytes
        n_classes = len(Priority) if mode == "priority" else 1
        self._q = [[deque() for _ in range(n_classes)] for _ in range(n_robots)]
        self._msg_id = [0] * n_robots
        self.completed: list[tuple[int, object]] = []       # (robot, tag) fully sent last step
        self.sent_tags: list[object] = []                   # the tag of each packet sent last step
        self.dropped: deque[tuple[int, object, str]] = deque(maxlen=DROP_LOG)   # (robot, tag, why), latest
        self.drops = 0                                      # every drop so far
        self.stats: Counter = Counter()

    @classmethod
    def from_config(cls, cfg: ChannelConfig, n_robots: int, mode: str = "priority",
                    key: bytes | None = None, hmac_bytes: int = 8) -> "Scheduler":
        return cls(cfg.bmax_bits, n_robots, mode, cfg.mtu_bytes, cfg.queue_bits, key, hmac_bytes)

    # ------------------------------------------------------------ queueing

    def enqueue(self, robot: int, packet: bytes, events, tag=None, key: Hashable | None = None) -> None:
        """Queue one encoded packet. events: the events it carries ('E1', ..., 'HB', 'claim',
        'status', 'raw') or a Priority. key: what a newer packet supersedes (priority mode;
        default: the class, for STRUCTURE and HEARTBEAT). tag comes back in completed/dropped."""
        cls = priority_for(events)
        if cls == Priority.URGENT or self.mode == "fifo":
            key = None
        elif key is None and cls >= Priority.STRUCTURE:
            key = cls
        if self.mode == "fifo" and self.queue_bits and self.queued_bits(robot) + 8 * len(packet) > self.queue_bits:
            self._log_drop(robot, tag, "tail-drop")
            self.stats["tail-drop"] += 1
            return
        packets = split_packet(packet, robot, self._msg_id[robot], self.max_bytes, self._key, self._hmac_bytes)
        if len(packets) > 1:
            self._msg_id[robot] = (self._msg_id[robot] + 1) & 0xFFFF
        queue = self._q[robot][cls if self.mode == "priority" else 0]
        if key is not None:
            for item in [i for i in queue if i.key == key and not i.started]:
                self._drop(queue, item, "superseded")
        queue.append(_Item(robot, cls, key, tag, packets))
        self.stats["enqueued"] += 1
        self._bound(robot)

    def _drop(self, queue: deque, item: _Item, why: str) -> None:
        queue.remove(item)
        self._log_drop(item.robot, item.tag, why)
        self.stats[why] += 1

    def _log_drop(self, robot: int, tag, why: str) -> None:
        self.dropped.append((robot, tag, why))
        self.drops += 1

    def drops_since(self, seen: int) -> list[tuple[int, object, str]]:
        """The drops after the first `seen` (a reader's cursor: it keeps `drops` for next time)."""
        new = self.drops - seen
        if new > len(self.dropped):
            raise RuntimeError(f"{new} drops since the last read, only {DROP_LOG} kept: read them more often")
        return list(islice(self.dropped, len(self.dropped) - new, None))

    def _bound(self, robot: int) -> None:
        """Drop not-started, non-urgent packets (lowest class, oldest first) while over bound."""
        if not self.queue_bits or self.mode == "fifo":
            return
        while self.queued_bits(robot) > self.queue_bits:
            victims = [(i.cls, n, q, i) for q in self._q[robot] for n, i in enumerate(q)
                       if i.cls != Priority.URGENT and not i.started]
            if not victims:
                return
            _, _, queue, item = min(victims, key=lambda v: (-v[0], v[1]))
            self._drop(queue, item, "overflow")

    def queued_bits(self, robot: int | None = None) -> int:
        robots = range(self.n_robots) if robot is None else [robot]
        return sum(i.bits_left for r in robots for q in self._q[r] for i in q)

    def queued(self, robot: int | None = None) -> int:
        robots = range(self.n_robots) if robot is None else [robot]
        return sum(len(q) for r in robots for q in self._q[r])

    # ------------------------------------------------------------ one step

    def schedule(self, step: int) -> list[tuple[int, bytes]]:
        """The packets sent this step, (robot, bytes), their bits summing to at most B_max."""
        budget = self.bmax_bits
        out: list[tuple[int, bytes]] = []
        self.completed, self.sent_tags = [], []
        start = step % self.n_robots if self.n_robots else 0
        order = list(range(start, self.n_robots)) + list(range(start))
        for c in range(len(self._q[0]) if self._q else 0):
            active = [r for r in order if self._q[r][c]]
            while active:
                still = []
                for r in active:
                    queue = self._q[r][c]
                    item = queue[0]
                    pkt = item.packets[item.next]
                    if 8 * len(pkt) > budget:
                        continue            # head blocked: this robot's class waits a step
                    budget -= 8 * len(pkt)
                    out.append((r, pkt))
                    self.sent_tags.append(item.tag)
                    item.next += 1
                    if item.next == len(item.packets):
                        queue.popleft()
                        self.completed.append((r, item.tag))
                    if queue:
                        still.append(r)
                active = still
        self.stats["sent_packets"] += len(out)
        self.stats["sent_bits"] += self.bmax_bits - budget
        return out
