"""ns-3's 802.11 as the radio channel (channel.backend: ns3; docs/ns3.md).

The same interface as comms/channel.py:Channel. Each robot is an ns-3 node with one 802.11
ad-hoc device (QoS on), placed each step where PyBullet puts the robot; every packet the
scheduler hands out (codec bytes, fragmented at ns3_mtu_bytes) goes out as one UDP broadcast
datagram, its EDCA access category from what it carries (access_category). ns-3's clock moves
step_s per step in lockstep with the episode: deliver(step) runs it to step x step_s, and what
reached a robot's socket by then is delivered.

Each packet's fate per receiver comes from ns-3's trace sources: 'delivered' (reached the UDP
socket), 'lost:phy-<reason>' (PhyRxDrop, ns-3's WifiPhyRxfailureReason in lower case, e.g.
lost:phy-txing: the receiver was transmitting), 'lost:phy-decode' (RxError: the PHY could not
decode it, a collision or too weak a signal), 'lost:phy-unheard' (nothing reached the
receiver's PHY: below its sensitivity), 'lost:mac-<reason>' (the sender's MAC dropped it
before it went on the air, e.g. lost:mac-expired: it waited in the MAC queue longer than
ns3_queue_delay_s) and 'lost:blackout'. A record is settled (its fate known for every receiver)
once the frame has left the sender, or been dropped, and 1 ms has passed; the radio logs it
then. A packet still queued when the episode ends has no row.

ns-3 has one simulator per process: building an Ns3Channel ends the previous one.
"""
from __future__ import annotations

import importlib.util
import math
import os
import sys
import tempfile
from collections import Counter, deque
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from testbed.comms import ns3_bridge as nb
from testbed.comms.channel import RECORD_LOG, PacketRecord
from testbed.comms.codec import _HEADER, _PRELUDE, TYPE_FRAGMENT, TYPE_SEMANTIC, packet_kind
from testbed.comms.ns3_obstacles import blocking_rects, crossings
from testbed.comms.settings import ChannelConfig

PIP_HINT = "pip install 'testbed[ns3]'"
# EDCA user priorities (802.1D): 6 maps to AC_VO, 5 AC_VI, 0 AC_BE, 1 AC_BK
USER_PRIORITY = {"AC_VO": 6, "AC_VI": 5, "AC_BE": 0, "AC_BK": 1}
AC_INDEX = {"AC_BE": 0, "AC_BK": 1, "AC_VI": 2, "AC_VO": 3}     # ns-3's AcIndex
MAC_DROP = {0: "enqueue", 1: "expired", 2: "retry", 3: "old"}   # WifiMacDropReason
SETTLE_NS = 1_000_000     # after a frame's end on air, a receiver with no event never heard it
ANTENNA_Z_M = 0.3         # antenna height above the floor


def available() -> bool:
    """Whether ns-3's Python bindings (the ns3 wheel) are installed."""
    return importlib.util.find_spec("ns") is not None


def require() -> None:
    """Raise ImportError with the install line when ns-3 is missing."""
    if not available():
        raise ImportError(f"channel.backend=ns3 needs ns-3's Python bindings: {PIP_HINT}")


def rate_bps(mode: str) -> float:
    """The bit rate of an ns-3 WifiMode name, e.g. DsssRate5_5Mbps -> 5.5e6."""
    return float(mode.split("Rate")[1].removesuffix("Mbps").replace("_", ".")) * 1e6


def scheduler_config(cfg: ChannelConfig, step_s: float) -> ChannelConfig:
    """What the scheduler works with under ns-3: packets cut at ns3_mtu_bytes (one 802.11 frame
    each) and a budget of the PHY rate x step_s, what the medium could carry at most, so the
    MAC, not a central budget, shares the air."""
    mtu = min(cfg.mtu_bytes, cfg.ns3_mtu_bytes) if cfg.mtu_bytes else cfg.ns3_mtu_bytes
    return cfg.model_copy(update={"bmax_bits": math.ceil(rate_bps(cfg.ns3_rate) * step_s), "mtu_bytes": mtu})


def access_category(packet: bytes) -> str:
    """Status and claims AC_VO; an object-only semantic update (poses) AC_VI; structure (edges,
    anchors), raw frames and fragments of them AC_BE; heartbeats AC_BK."""
    kind = packet_kind(packet)
    if kind in ("claim", "status"):
        return "AC_VO"
    if kind == "heartbeat":
        return "AC_BK"
    present = _PRELUDE.size + _HEADER.size      # the semantic update's section flags
    if packet[1] == TYPE_SEMANTIC and len(packet) > present and packet[present] == 0:
        return "AC_VI"
    return "AC_BE"


@contextmanager
def _quiet():
    """Silence what the C++ side prints on import (cling's 'Failed to materialize symbols'),
    keeping it for the error if something fails."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        try:
            yield
        except Exception as e:
            sink.seek(0)
            tail = sink.read()[-2000:].decode(errors="replace")
            raise RuntimeError(f"ns-3 failed to load: {e}\n{tail}") from e
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)


_GBL = None
_LIVE = [0]      # the number of the team whose simulation is live (one per process)


def load():
    """Import ns-3 and compile the bridge once per process; returns cppyy's global namespace."""
    global _GBL
    if _GBL is None:
        require()
        with _quiet():
            from ns import ns  # noqa: F401  (loads every ns-3 module's headers and libraries)
            import cppyy

            cppyy.cppdef(nb.SOURCE)
        _GBL = cppyy.gbl
    return _GBL


@dataclass
class Ns3Record(PacketRecord):
    """A PacketRecord whose outcomes arrive as ns-3 plays the packet out."""
    settled: bool = False
    uid: int = -1
    ends_ns: int = -1       # when the frame left the sender (or was dropped) [ns]


class Ns3Channel:
    def __init__(self, cfg: ChannelConfig, n_robots: int, rng: np.random.Generator, step_s: float,
                 blackouts: list[tuple[int, int]] = (), obstacles=()):
        """obstacles: the world's static boxes (config.Box); with ns3_obstacle_loss_db > 0 each
        one taller than the antennas that the line between two robots crosses adds that loss."""
        if step_s <= 0:
            raise ValueError("step_s must be positive")
        gbl = load()
        self.cfg, self.n, self.step_s = cfg, n_robots, step_s
        self.step_ns = round(step_s * 1e9)
        self.blackouts = [tuple(w) for w in cfg.blackouts] + [tuple(w) for w in blackouts]
        self.records: deque[PacketRecord] = deque(maxlen=RECORD_LOG)
        self.sent = 0
        self.stats: Counter = Counter()
        self.rng = rng
        self.seed = int(rng.integers(1, 2**31 - 1))     # ns-3's RNG, from the run's seed
        self._outbox: dict[int, list] = {}             # robot -> (record, bytes) of this step
        self._air: dict[int, tuple[Ns3Record, bytes]] = {}   # uid -> record, bytes
        self._placed_step = None
        self._ready: list[tuple[int, int, bytes]] = []
        gbl.tb.Reset()                                  # the previous team's simulation ends
        _LIVE[0] += 1
        self._team = _LIVE[0]
        self.bridge = gbl.tb.Bridge()
        self.bridge.Build(n_robots, cfg.ns3_standard, cfg.ns3_rate, cfg.ns3_tx_dbm, cfg.ns3_propagation,
                          cfg.ns3_pathloss_exponent, cfg.ns3_pl0_db, cfg.ns3_queue_delay_s, self.seed, 1,
                          cfg.ns3_obstacle_loss_db > 0)
        self._rects = blocking_rects(obstacles, ANTENNA_Z_M) if cfg.ns3_obstacle_loss_db > 0 else None
        self._crossings = np.zeros((n_robots, n_robots), int)    # what ns-3's matrix model holds
        self._reason_name = {}

    def in_blackout(self, step: int) -> bool:
        return any(a <= step <= b for a, b in self.blackouts)

    def place(self, positions) -> None:
        """Put every node where its robot is: (n_robots, 2 or 3) metres."""
        p = np.asarray(positions, float)
        for i in range(self.n):
            self.bridge.Place(i, float(p[i, 0]), float(p[i, 1]), float(p[i, 2]) if p.shape[1] > 2 else ANTENNA_Z_M)
        if self._rects is not None:
            self._set_obstacle_loss(crossings(p, self._rects))

    def _set_obstacle_loss(self, count: np.ndarray) -> None:
        """Tell ns-3 the extra loss of the pairs whose count of obstacles between them changed."""
        for i, j in zip(*np.nonzero(np.triu(count != self._crossings, 1))):
            self.bridge.SetObstacleLoss(int(i), int(j), float(count[i, j] * self.cfg.ns3_obstacle_loss_db))
        self._crossings = count

    def begin_step(self, step: int, positions) -> None:
        """Play ns-3 to the end of the previous step and put every node where its robot is now,
        so that whatever is on the air this step (frames still queued from earlier steps too)
        travels between current positions. Once per step, before the step's sends."""
        self._run_to(step - 1)
        if positions is not None:
            self.place(positions)
        self._placed_step = step

    def send(self, step: int, sender: int, packet: bytes, positions=None) -> Ns3Record:
        """Queue a packet for the sender's socket this step; deliver hands it over and fills
        in its outcomes. positions: the robots' true positions, used at the step's first
        packet unless begin_step placed the nodes already (nodes stay where they were
        without)."""
        if self._placed_step != step:          # the step's first packet
            self.begin_step(step, positions)
        rec = Ns3Record(self.sent, step, sender, packet_kind(packet), 8 * len(packet), -1,
                        fragment=len(packet) > 1 and packet[1] == TYPE_FRAGMENT)
        self.records.append(rec)
        self.sent += 1
        if self.in_blackout(step):
            self._settle_all(rec, "lost:blackout", step)
        else:
            self._outbox.setdefault(sender, []).append((rec, packet))
        return rec

    def deliver(self, step: int) -> list[tuple[int, int, bytes]]:
        """Hand this step's packets over and run ns-3 to the end of the step; the packets that
        reached a socket by then: (receiver, sender, bytes), in arrival order.

        A robot's K packets of a step go to its socket evenly spread over the step, at
        phase + k step_s / K (phase drawn in [0, step_s / K) per robot and step): the stream
        at its average rate, as an unsynchronised radio sends it. All at once at every step's
        start would make every robot contend at the same instant and collide far more."""
        for sender in sorted(self._outbox):
            out = self._outbox[sender]
            spacing = self.step_ns // len(out)
            phase = int(self.rng.integers(0, max(spacing, 1)))
            for k, (rec, packet) in enumerate(out):
                rec.uid = int(self.bridge.Send(sender, packet, USER_PRIORITY[access_category(packet)],
                                               phase + k * spacing))
                self._air[rec.uid] = (rec, packet)
        self._outbox = {}
        self._run_to(step)
        out, self._ready = self._ready, []
        return out

    def pending(self) -> int:
        return len(self._air)

    def queued_frames(self, robot: int, ac: str) -> int:
        """Frames waiting in a robot's MAC queue of one access category."""
        return int(self.bridge.QueuedFrames(robot, AC_INDEX[ac]))

    # ------------------------------------------------------------ ns-3's events

    def _run_to(self, step: int) -> None:
        """Advance ns-3 to the end of `step` (no-op if it is there) and read what happened."""
        if self._team != _LIVE[0]:
            raise RuntimeError("this ns-3 channel was ended by a newer one (one simulation per process)")
        t = step * self.step_ns
        if self.bridge.Now() < t:
            self.bridge.RunUntil(t)
        self._read_events(step)

    def _read_events(self, step: int) -> None:
        events = self.bridge.events
        for e in events:
            entry = self._air.get(int(e.uid))
            if entry is None:
                continue                      # not a testbed packet, or settled already
            rec, packet = entry
            kind, node = int(e.kind), int(e.node)
            if kind == nb.TX_END:
                rec.ends_ns = int(e.ns)
            elif kind in (nb.MAC_DROP, nb.PHY_TX_DROP):
                why = f"lost:mac-{MAC_DROP.get(int(e.reason), 'drop')}" if kind == nb.MAC_DROP else "lost:phy-tx-drop"
                self._settle_all(rec, why, step)
                del self._air[rec.uid]
            elif node != rec.sender and node not in rec.outcome:
                if kind == nb.RX_DELIVERED:
                    if self.in_blackout(step):
                        self._set(rec, node, "lost:blackout")
                    else:
                        self._set(rec, node, "delivered")
                        self._ready.append((node, rec.sender, packet))
                elif kind == nb.RX_PHY_DROP:
                    self._set(rec, node, "lost:phy-" + self._reason(int(e.reason)))
                elif kind == nb.RX_ERROR:
                    self._set(rec, node, "lost:phy-decode")
        self.bridge.Clear()
        now = self.bridge.Now()
        for uid, (rec, _) in list(self._air.items()):
            heard_all = len(rec.outcome) == self.n - 1
            if heard_all or (rec.ends_ns >= 0 and now - rec.ends_ns >= SETTLE_NS):
                for r in range(self.n):
                    if r != rec.sender and r not in rec.outcome:
                        self._set(rec, r, "lost:phy-unheard")
                rec.outcome = dict(sorted(rec.outcome.items()))    # receiver order, as Channel's
                rec.due_step = max(rec.step, -(-rec.ends_ns // self.step_ns)) if rec.ends_ns >= 0 else step
                rec.settled = True
                del self._air[uid]

    def _reason(self, code: int) -> str:
        if code not in self._reason_name:
            self._reason_name[code] = str(load().tb.RxReasonName(code)).lower().replace("_", "-")
        return self._reason_name[code]

    def _set(self, rec: Ns3Record, receiver: int, outcome: str) -> None:
        rec.outcome[receiver] = outcome
        self.stats[outcome] += 1

    def _settle_all(self, rec: Ns3Record, outcome: str, step: int) -> None:
        for r in range(self.n):
            if r != rec.sender and r not in rec.outcome:
                self._set(rec, r, outcome)
        rec.outcome = dict(sorted(rec.outcome.items()))
        rec.due_step, rec.settled = step, True
