"""Genuine team traffic and the forgeries an attacker on the radio can make of it, for the
wire's security tests and scripts/fuzz_codec.py.

The attacker hears every packet and can send any bytes, but does not hold the team key:
- wrong-key: a well-formed packet tagged under another key;
- untagged: a well-formed packet without a tag (only CRC32, which anyone recomputes);
- foreign-id: a packet from an id outside the team, or the receiver's own, tagged with the
  team key (an insider's slip: the team check, not the tag, must catch it);
- replayed: a genuine packet (or fragment) heard earlier, sent again unchanged;
- far-future: a sender's id with sequence number 2^32 - 1, under a wrong key or untagged;
- forged-fragment: a fragment naming a genuine sender and the message id of a genuine
  fragmented message in flight, with another count, under a wrong key or untagged.
"""
from __future__ import annotations

import secrets

import numpy as np

from testbed.comms.codec import TYPE_SEMANTIC, encode, split_packet
from testbed.comms.messages import (Anchors, Claim, EdgeMask, Fragment, Header, Heartbeat, RawPayload,
                                    SemanticUpdate, StatusChange)
from testbed.types import Entity, Status

FORGERY_KINDS = ("wrong-key", "untagged", "foreign-id", "replayed", "far-future", "forged-fragment")
SEQ_MAX = 2**32 - 1


def sample_message(rng: np.random.Generator, robot: int, seq: int):
    """One message of a random kind from robot, as the talkers send them (small sizes)."""
    h = Header(robot, seq, float(rng.uniform(0, 1e5)), *rng.uniform(-10, 10, 2), float(rng.uniform(-3, 3)),
               np.eye(3) * float(rng.uniform(1e-4, 1)))
    kind = int(rng.integers(6))
    if kind == 0:
        n = int(rng.integers(0, 80))
        edges = EdgeMask(rng.random(tuple(rng.integers(4, 64, 2))) < rng.choice([0.02, 0.3]), 0.05,
                         *rng.uniform(-10, 10, 2), 0.0)
        anchors = Anchors(rng.uniform(0, 20, (n, 3)), rng.random(n)) if n else None
        objs = [Entity(int(rng.integers(2**31)), "red", *rng.uniform(0, 20, 2), 0.1, 0.0, 0.2)
                for _ in range(int(rng.integers(0, 4)))]
        return SemanticUpdate(h, edges, anchors, objs)
    if kind == 1:
        return Claim(h, int(rng.integers(2**31)), robot, h.stamp, float(rng.uniform(0, 50)))
    if kind == 2:
        return StatusChange(h, int(rng.integers(2**31)), Status.CARRIED, min(robot, 254), h.stamp, 1.0, 2.0, 0.1, "red")
    if kind == 3:
        return Heartbeat(h, bool(rng.integers(2)), int(rng.integers(-1, 100)), (1.0, 2.0))
    if kind == 4:
        return RawPayload(h, cloud=rng.normal(0, 5, (int(rng.integers(1, 40)), 3)))
    return RawPayload(h, rng.integers(0, 256, (6, 8, 3), dtype=np.uint8),
                      rng.integers(0, 9000, (6, 8), dtype=np.uint16), 5.0, 5.0, 4.0, 3.0)


def big_update(rng: np.random.Generator, robot: int, seq: int) -> SemanticUpdate:
    """A semantic update that needs several fragments at a 1,500-byte MTU."""
    return SemanticUpdate(Header(robot, seq, float(seq)), EdgeMask(rng.random((128, 128)) < 0.5, 0.05),
                          Anchors(rng.uniform(0, 20, (600, 3)), rng.random(600)))


class Forger:
    """Forgeries against a receiver `me` in a team of n_robots keyed with `key`."""

    def __init__(self, rng: np.random.Generator, n_robots: int, me: int, key: bytes, hmac_bytes: int = 8,
                 compress: bool = True):
        self.rng, self.n, self.me, self.key, self.hmac_bytes = rng, n_robots, me, key, hmac_bytes
        self.compress = compress
        self.heard: list[bytes] = []          # genuine packets seen on the air

    def _teammate(self) -> int:
        return int(self.rng.choice([r for r in range(self.n) if r != self.me]))

    def _outsider_key(self):
        """A wrong key, or none (untagged)."""
        return secrets.token_bytes(32) if self.rng.random() < 0.5 else None

    def _encode(self, msg, key) -> bytes:
        return encode(msg, key, self.hmac_bytes, self.compress)

    def forge(self, kind: str, in_flight: list[bytes] = ()) -> bytes:
        """One forged packet of this kind; in_flight: genuine fragments of a message on its way."""
        rng = self.rng
        seq = int(rng.integers(1, 1 << 20))
        if kind == "wrong-key":
            return self._encode(sample_message(rng, self._teammate(), seq), secrets.token_bytes(32))
        if kind == "untagged":
            return self._encode(sample_message(rng, self._teammate(), seq), None)
        if kind == "foreign-id":
            robot = int(rng.choice([self.me, int(rng.integers(self.n, 256))]))
            return self._encode(sample_message(rng, robot, seq), self.key)
        if kind == "replayed":
            return self.heard[int(rng.integers(len(self.heard)))]
        if kind == "far-future":
            return self._encode(sample_message(rng, self._teammate(), SEQ_MAX), self._outsider_key())
        if kind == "forged-fragment":
            if in_flight:
                robot, msg_id = in_flight[0][3], int.from_bytes(in_flight[0][4:6], "big")
            else:
                robot, msg_id = self._teammate(), int(rng.integers(1 << 16))
            count = int(rng.integers(1, 12))
            frag = Fragment(robot, msg_id, int(rng.integers(count)), count, TYPE_SEMANTIC,
                            rng.integers(0, 256, int(rng.integers(1, 200)), dtype=np.uint8).tobytes())
            return encode(frag, self._outsider_key(), self.hmac_bytes)
        raise ValueError(f"unknown forgery {kind!r}; expected one of {FORGERY_KINDS}")


def genuine_fragments(rng: np.random.Generator, robot: int, seq: int, msg_id: int, key: bytes,
                      hmac_bytes: int = 8, mtu: int = 1200) -> list[bytes]:
    """A genuine fragmented semantic update, as the scheduler splits it."""
    return split_packet(encode(big_update(rng, robot, seq), key, hmac_bytes), robot, msg_id, mtu, key, hmac_bytes)
