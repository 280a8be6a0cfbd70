"""The radio: a broadcast channel that delivers, delays, corrupts or drops each packet.

Every packet sent goes to every other robot, each receiver drawing its own fate:
- loss model (cfg.loss_model):
  - none: nothing is lost;
  - bernoulli: lost with probability cfg.loss;
  - gilbert-elliott: per directed link (sender, receiver) a two-state Markov chain advanced
    once per packet on that link, good->bad with ge_p, bad->good with ge_r, loss ge_loss_good
    / ge_loss_bad in each state; links start in the stationary state. Steady-state share of
    bad: p / (p + r); mean bad run 1 / r packets;
  - range: log-distance path loss PL(d) = PL0 + 10 n log10(d / d0) (d clamped to >= d0),
    SNR = tx - PL - noise [dB]; BPSK (or Gray-coded QPSK, the same per bit) in AWGN taking
    Eb/N0 = SNR: BER = Q(sqrt(2 SNR)) = erfc(sqrt(SNR)) / 2; PER = 1 - (1 - BER)^bits.
    Distances come from the positions passed to send (the physical robots).
- bit errors: with bit_error_rate > 0 a delivered copy has Binomial(bits, BER) bits flipped
  (its CRC then fails at the receiver: recorded as 'corrupted', still delivered).
- blackouts: a packet sent, or due, in a window [a, b] of steps is lost for everyone.
- latency: latency_s + airtime, where airtime = (bits already sent this step + own bits) /
  bitrate_bps: the shared medium carries one packet at a time. A packet is delivered in step
  step + floor(delay / step_s), so the same step when the delay is under one step.
All randomness comes from the Generator passed in.
`records` keeps the latest RECORD_LOG packets' records (a long episode's stays bounded); `stats`
counts every outcome.
"""
from __future__ import annotations

import heapq
import math
from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np

from testbed.comms.codec import TYPE_FRAGMENT, packet_kind
from testbed.comms.settings import ChannelConfig

RECORD_LOG = 4096   # packet records kept


def path_loss_db(d: float, cfg: ChannelConfig) -> float:
    return cfg.range_pl0_db + 10 * cfg.range_n * math.log10(max(d, cfg.range_d0_m) / cfg.range_d0_m)


def bit_error_rate(d: float, cfg: ChannelConfig) -> float:
    """BPSK/QPSK bit error rate in AWGN at distance d: Q(sqrt(2 SNR))."""
    snr_db = cfg.range_tx_dbm - path_loss_db(d, cfg) - cfg.range_noise_dbm
    return 0.5 * math.erfc(math.sqrt(10 ** (snr_db / 10)))


def packet_error_rate(d: float, bits: int, cfg: ChannelConfig) -> float:
    ber = bit_error_rate(d, cfg)
    return 1.0 if ber >= 1 else -math.expm1(bits * math.log1p(-ber))


@dataclass
class PacketRecord:
    """One packet on the air, for the trace. kind: the message kind (a fragment reports what
    it carries, and sets fragment). outcome per receiver: 'delivered', 'corrupted' (delivered
    with flipped bits), 'lost:loss', 'lost:burst', 'lost:range' or 'lost:blackout'."""
    pid: int
    step: int
    sender: int
    kind: str
    bits: int
    due_step: int
    fragment: bool = False
    outcome: dict[int, str] = field(default_factory=dict)
    flips: dict[int, int] = field(default_factory=dict)

    def row(self) -> dict:
        counts = Counter(self.outcome.values())
        return {"pid": self.pid, "step": self.step, "sender": self.sender, "kind": self.kind,
                "fragment": self.fragment, "bits": self.bits, "due_step": self.due_step,
                "delivered": counts["delivered"], "corrupted": counts["corrupted"],
                "lost": sum(v for k, v in counts.items() if k.startswith("lost"))}


class Channel:
    def __init__(self, cfg: ChannelConfig, n_robots: int, rng: np.random.Generator, step_s: float,
                 blackouts: list[tuple[int, int]] = ()):
        if step_s <= 0:
            raise ValueError("step_s must be positive")
        self.cfg, self.n, self.rng, self.step_s = cfg, n_robots, rng, step_s
        self.blackouts = [tuple(w) for w in cfg.blackouts] + [tuple(w) for w in blackouts]
        self.records: deque[PacketRecord] = deque(maxlen=RECORD_LOG)   # the latest packets
        self.sent = 0                                                   # packets sent so far
        self.stats: Counter = Counter()
        self._pending: list[tuple[int, int, int, int, bytes]] = []  # due, pid, receiver, sender, data
        self._air_step, self._air_bits = None, 0
        self._bad = None
        if cfg.loss_model == "gilbert-elliott":
            p, r = cfg.ge_p, cfg.ge_r
            self._bad = rng.random((n_robots, n_robots)) < (p / (p + r) if p + r > 0 else 0.0)

    def in_blackout(self, step: int) -> bool:
        return any(a <= step <= b for a, b in self.blackouts)

    def send(self, step: int, sender: int, packet: bytes, positions=None) -> PacketRecord:
        """Put a packet on the air. positions: (n_robots, 2 or 3) true positions, needed by the
        range model only."""
        bits = 8 * len(packet)
        if self._air_step != step:
            self._air_step, self._air_bits = step, 0
        self._air_bits += bits
        delay = self.cfg.latency_s + (self._air_bits / self.cfg.bitrate_bps if self.cfg.bitrate_bps else 0.0)
        due = step + math.floor(delay / self.step_s + 1e-9)
        rec = PacketRecord(self.sent, step, sender, packet_kind(packet), bits, due,
                           fragment=len(packet) > 1 and packet[1] == TYPE_FRAGMENT)
        self.records.append(rec)
        self.sent += 1
        blackout = self.in_blackout(step) or self.in_blackout(due)
        if self.cfg.loss_model == "range" and positions is None:
            raise ValueError("the range loss model needs robot positions")
        for r in range(self.n):
            if r == sender:
                continue
            why = "lost:blackout" if blackout else self._loss(sender, r, bits, positions)
            if why is None:
                data, flips = self._corrupt(packet)
                why = "corrupted" if flips else "delivered"
                if flips:
                    rec.flips[r] = flips
                heapq.heappush(self._pending, (due, rec.pid, r, sender, data))
            rec.outcome[r] = why
            self.stats[why] += 1
        return rec

    def _loss(self, s: int, r: int, bits: int, positions) -> str | None:
        """Why the copy for receiver r is lost, or None if it gets through."""
        cfg, rng = self.cfg, self.rng
        if cfg.loss_model == "bernoulli":
            return "lost:loss" if cfg.loss > 0 and rng.random() < cfg.loss else None
        if cfg.loss_model == "gilbert-elliott":
            bad = self._bad[s, r]
            bad = not (rng.random() < cfg.ge_r) if bad else rng.random() < cfg.ge_p
            self._bad[s, r] = bad
            p = cfg.ge_loss_bad if bad else cfg.ge_loss_good
            return "lost:burst" if rng.random() < p else None
        if cfg.loss_model == "range":
            d = float(np.linalg.norm(np.asarray(positions[s], float) - np.asarray(positions[r], float)))
            return "lost:range" if rng.random() < packet_error_rate(d, bits, cfg) else None
        return None

    def _corrupt(self, packet: bytes) -> tuple[bytes, int]:
        ber, bits = self.cfg.bit_error_rate, 8 * len(packet)
        if ber <= 0 or bits == 0:
            return packet, 0
        k = int(self.rng.binomial(bits, ber))
        if k == 0:
            return packet, 0
        pos = self.rng.choice(bits, size=k, replace=False)
        arr = np.frombuffer(packet, np.uint8).copy()
        np.bitwise_xor.at(arr, pos >> 3, (1 << (7 - (pos & 7))).astype(np.uint8))
        return arr.tobytes(), k

    def deliver(self, step: int) -> list[tuple[int, int, bytes]]:
        """Packets arriving by this step: (receiver, sender, bytes), in send order."""
        out = []
        while self._pending and self._pending[0][0] <= step:
            _, _, r, s, data = heapq.heappop(self._pending)
            out.append((r, s, data))
        return out

    def pending(self) -> int:
        return len(self._pending)
