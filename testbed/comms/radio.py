"""The team's radio for one episode: encode, queue under the shared budget, put on the
lossy channel, verify and decode at each receiver. It counts the bits that really crossed
the channel, by message section, and logs every packet and every drop (comms/packet_log.py)."""
from __future__ import annotations

from collections import Counter

import numpy as np

from testbed import plugins
from testbed.comms.codec import encode_sized, packet_kind
from testbed.comms.inbox import Inbox
from testbed.comms.keys import team_key
from testbed.comms.packet_log import PacketLog, Posted
from testbed.comms.scheduler import Scheduler
from testbed.config import Config


class Radio:
    def __init__(self, cfg: Config, n_robots: int, rng: np.random.Generator, fifo: bool,
                 log_path=None, obstacles=()):
        """log_path: where to stream packets.parquet to (None: the log stays in memory).
        obstacles: the world's static boxes, for the ns-3 channel's obstacle loss."""
        self.cfg = cfg
        cc = cfg.comms
        self.key = team_key(cc.key_file) if cc.authenticate else None   # held here only, never written
        self.hmac_bytes, self.max_bytes = cc.hmac_bytes, cc.max_message_bytes
        self.compress = cc.compress and not fifo   # raw frames go as they are
        f = cfg.faults
        blackouts = [(f.blackout_start, f.blackout_end)] if f.blackout_start >= 0 else []
        if cfg.channel.backend == "ns3":      # ns-3's MAC shares the air (comms/ns3_channel.py)
            from testbed.comms.ns3_channel import Ns3Channel, scheduler_config

            sched_cfg = scheduler_config(cfg.channel, cfg.rates.step_s)
            self.channel = Ns3Channel(cfg.channel, n_robots, rng, cfg.rates.step_s, blackouts=blackouts,
                                       obstacles=obstacles)
        else:
            sched_cfg = cfg.channel
            channel_model = plugins.CHANNELS.get(cfg.channel.model)   # comms.channel.Channel by default
            self.channel = channel_model(cfg.channel, n_robots, rng, cfg.rates.step_s, blackouts=blackouts)
        self.scheduler = Scheduler.from_config(sched_cfg, n_robots, "fifo" if fifo else "priority",
                                               key=self.key, hmac_bytes=self.hmac_bytes)
        self._on_air = []                # (posted, record) whose fate is not logged yet
        self.inboxes = [Inbox.from_config(cc, r, n_robots, self.key) for r in range(n_robots)]
        self.seq = [0] * n_robots
        self.bits_sent = 0               # bits that crossed the channel
        self.bits_by_kind = Counter()    # bits of fully sent messages, by section (header, edges, ...)
        self.log = PacketLog(log_path)
        self.now = 1                     # the step being played (episodes count from 1): what
                                         # is posted now is scheduled first by step(self.now)
        self._seen_drops = 0

    def next_seq(self, robot: int) -> int:
        self.seq[robot] += 1
        return self.seq[robot]

    def post(self, robot: int, msg, events, key=None, tag=None) -> None:
        packet, sections = encode_sized(msg, self.key, self.hmac_bytes, self.compress, self.max_bytes)
        posted = Posted(tag, sections, len(packet), packet_kind(packet), self.now)
        self.scheduler.enqueue(robot, packet, events, tag=posted, key=key)

    def step(self, step: int, positions: np.ndarray) -> list[tuple[int, int, object]]:
        """Send what fits this step; returns (receiver, sender, message) delivered now."""
        sched = self.scheduler
        for robot, posted, why in sched.drops_since(self._seen_drops):
            self.log.drop(step, robot, posted, why)
        self._seen_drops = sched.drops
        if hasattr(self.channel, "begin_step"):   # ns-3: every node placed, sends or not
            self.channel.begin_step(step, positions)
        for (robot, packet), posted in zip(sched.schedule(step), sched.sent_tags):
            self._on_air.append((posted, self.channel.send(step, robot, packet, positions)))
            self.bits_sent += 8 * len(packet)
        arrived = self.channel.deliver(step)
        self._log_settled()
        self.log.end_step()
        self.now = step + 1
        for robot, posted in sched.completed:
            for k, v in posted.sections.items():
                self.bits_by_kind[k] += v
        out = []
        for receiver, sender, data in arrived:
            msg = self.inboxes[receiver].receive(step, data)
            if msg is not None:
                out.append((receiver, sender, msg))
        return out

    def _log_settled(self) -> None:
        """Log the packets whose fate is known: all of them on the built-in channel, on ns-3
        those it has played out (a record's `settled`)."""
        still = []
        for posted, rec in self._on_air:
            if getattr(rec, "settled", True):
                self.log.sent(posted, rec)
            else:
                still.append((posted, rec))
        self._on_air = still

    def completed_tags(self) -> list[tuple[int, object]]:
        return [(r, posted.tag) for r, posted in self.scheduler.completed]

    def bits_by_section(self) -> dict:
        """Sent bits by section; 'partial' is what went out of messages still being fragmented."""
        out = {k: int(v) for k, v in self.bits_by_kind.items() if v}
        rest = self.bits_sent - sum(out.values())
        if rest:
            out["partial"] = int(rest)
        return out

    def rejected(self) -> dict:
        total = Counter()
        for ib in self.inboxes:
            total.update(ib.rejected)
        return dict(total)
