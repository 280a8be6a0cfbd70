"""A receiver's front door: packet bytes in, verified messages out, every refusal counted.

In order, a packet must: pass the codec (CRC, then the team's HMAC tag, then a bounded parse:
codec.py); name a team member other than the receiver as its sender ('foreign'); for a
fragment, belong to a message not already completed and fit the reassembly bounds; and, whole,
carry a sequence number the sender's replay window has not seen ('replay').

Replay window (as IPsec's and DTLS's): per sender, the highest sequence number accepted and a
bitmap of the `window` numbers below it. A number above the highest moves the window up; one
inside it is accepted once; one below it is refused. The window only moves on packets that
passed the tag check, so with authentication on a forger without the key cannot move it (a far
-future number of theirs is refused as 'hmac' before it is looked at).

Reassembly is bounded in count (reassembly_messages incomplete messages; the oldest goes
first: 'evicted'), bytes (each message at most max_message_bytes: 'oversized'; all together at
most PENDING_MESSAGES x max_message_bytes: 'evicted') and age (timeout_steps: 'expired'). A fragment of
one of a sender's last COMPLETED_IDS completed messages is a replay.

Reasons counted in `rejected`: the codec's (crc, hmac, untagged, truncated, version, type,
malformed, oversized), foreign, replay, and for incomplete messages dropped: expired, evicted.
"""
from __future__ import annotations

from collections import Counter, deque

from testbed.comms.codec import CodecError, decode
from testbed.comms.messages import Fragment
from testbed.comms.settings import MAX_MESSAGE_BYTES

COMPLETED_IDS = 64   # per sender, message ids remembered as completed
PENDING_MESSAGES = 4   # incomplete messages' bytes, all together, at most this many maximal messages


class ReplayFilter:
    """Per receiver: accept each (robot id, sequence number) once, and nothing `window` or more
    below the highest number accepted from that robot (a sliding bitmap). The first packet from
    a robot is accepted whatever its number. Senders number every packet they encode from one
    counter per robot; gaps (superseded or dropped packets) are fine."""

    def __init__(self, window: int = 64):
        self.window = window
        self._hi: dict[int, int] = {}
        self._seen: dict[int, int] = {}   # bit i set: seq hi - i seen

    def accept(self, robot_id: int, seq: int) -> bool:
        hi = self._hi.get(robot_id)
        if hi is None or seq > hi:
            shift = 0 if hi is None else seq - hi
            seen = 0 if hi is None or shift >= self.window else self._seen[robot_id] << shift
            self._hi[robot_id], self._seen[robot_id] = seq, (seen | 1) & ((1 << self.window) - 1)
            return True
        age = hi - seq
        if age >= self.window or self._seen[robot_id] >> age & 1:
            return False
        self._seen[robot_id] |= 1 << age
        return True


class Reassembler:
    """Collects fragments per (robot, message id); hands back the whole packet when complete.
    Refuses (CodecError) a fragment it must not take; counts what it drops in `counts`."""

    def __init__(self, timeout_steps: int = 50, max_messages: int = 32,
                 max_message_bytes: int = MAX_MESSAGE_BYTES, counts: Counter | None = None):
        self.timeout_steps = timeout_steps
        self.max_messages = max_messages
        self.max_message_bytes = max_message_bytes
        self.counts = Counter() if counts is None else counts
        self._pending: dict[tuple[int, int], dict] = {}
        self._done: dict[int, deque] = {}       # robot -> its latest completed message ids
        self.expired = 0

    def push(self, step: int, frag: Fragment) -> bytes | None:
        self.expire(step)
        key = (frag.robot_id, frag.msg_id)
        if frag.msg_id in self._done.get(frag.robot_id, ()):
            raise CodecError("fragment of a message already delivered", "replay")
        if frag.index < frag.count - 1 and len(frag.data) * (frag.count - 1) > self.max_message_bytes:
            raise CodecError("fragments declare a message over the limit", "oversized")
        entry = self._pending.get(key)
        if entry is None or entry["count"] != frag.count or entry["inner"] != frag.inner_type:
            if entry is not None:                # a reused message id replaces the stale entry
                del self._pending[key]
                self._drop("evicted")
            entry = {"count": frag.count, "inner": frag.inner_type, "first": step, "pieces": {}, "size": 0}
            self._pending[key] = entry
        if frag.index in entry["pieces"]:
            raise CodecError("fragment received twice", "replay")
        if entry["size"] + len(frag.data) > self.max_message_bytes:
            del self._pending[key]
            raise CodecError("reassembled message over the limit", "oversized")
        entry["pieces"][frag.index] = frag.data
        entry["size"] += len(frag.data)
        if len(entry["pieces"]) == entry["count"]:
            del self._pending[key]
            self._done.setdefault(frag.robot_id, deque(maxlen=COMPLETED_IDS)).append(frag.msg_id)
            return b"".join(entry["pieces"][i] for i in range(entry["count"]))
        while len(self._pending) > self.max_messages or self.pending_bytes() > PENDING_MESSAGES * self.max_message_bytes:
            del self._pending[min(self._pending, key=lambda k: self._pending[k]["first"])]
            self._drop("evicted")
        return None

    def pending_bytes(self) -> int:
        return sum(e["size"] for e in self._pending.values())

    def _drop(self, why: str) -> None:
        self.counts[why] += 1

    def expire(self, step: int) -> None:
        """Drop the incomplete messages older than timeout_steps."""
        for key in [k for k, e in self._pending.items() if step - e["first"] > self.timeout_steps]:
            del self._pending[key]
            self.expired += 1
            self._drop("expired")


class Inbox:
    """One receiver (robot `me` in a team of n_robots): see the module's docstring."""

    def __init__(self, me: int, n_robots: int, key: bytes | None = None, hmac_bytes: int = 8,
                 window: int = 64, timeout_steps: int = 50, max_messages: int = 32,
                 max_message_bytes: int = MAX_MESSAGE_BYTES):
        self.me, self.n_robots = me, n_robots
        self.key, self.hmac_bytes, self.max_bytes = key, hmac_bytes, max_message_bytes
        self.replay = ReplayFilter(window)
        self.rejected: Counter = Counter()
        self.fragments = Reassembler(timeout_steps, max_messages, max_message_bytes, self.rejected)

    @classmethod
    def from_config(cls, comms, me: int, n_robots: int, key: bytes | None) -> "Inbox":
        return cls(me, n_robots, key, comms.hmac_bytes, comms.replay_window, comms.reassembly_timeout_steps,
                   comms.reassembly_messages, comms.max_message_bytes)

    def receive(self, step: int, data: bytes):
        """The message, or None if rejected or still waiting for fragments."""
        self.fragments.expire(step)
        try:
            msg = self._verified(step, data)
        except CodecError as e:
            self.rejected[e.reason] += 1
            return None
        if msg is None:
            return None
        if not self.replay.accept(msg.header.robot_id, msg.header.seq):
            self.rejected["replay"] += 1
            return None
        return msg

    def _decode(self, data: bytes):
        msg = decode(data, self.key, self.hmac_bytes, self.max_bytes)
        sender = msg.robot_id if isinstance(msg, Fragment) else msg.header.robot_id
        if not 0 <= sender < self.n_robots or sender == self.me:
            raise CodecError(f"sender {sender} is not a teammate", "foreign")
        return msg

    def _verified(self, step: int, data: bytes):
        msg = self._decode(data)
        if not isinstance(msg, Fragment):
            return msg
        whole = self.fragments.push(step, msg)
        if whole is None:
            return None
        inner = self._decode(whole)
        if isinstance(inner, Fragment) or inner.header.robot_id != msg.robot_id:
            raise CodecError("reassembled packet is a fragment or names another sender")
        return inner
