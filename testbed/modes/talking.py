"""What the semantic and raw modes share: a radio over the configured channel model, one talker
(what a robot sends) and one fusion (what it does with what it hears) per robot."""
from __future__ import annotations

import numpy as np

from testbed.modes.base import Mode


class RadioMode(Mode):
    fifo = False   # True: one first-in first-out queue per robot; False: priority classes

    def start(self) -> None:
        from testbed.comms.radio import Radio

        ep = self.ep
        log = ep.stream_dir / "packets.parquet" if ep.stream_dir else None
        self.radio = Radio(ep.cfg, len(ep.agents), ep.seeds.channel, fifo=self.fifo, log_path=log,
                           obstacles=ep.layout.boxes)
        self.talkers, self.fusions = [], []
        for i in range(len(ep.agents)):
            talker, fusion = self.make_talker(i)
            self.talkers.append(talker)
            self.fusions.append(fusion)

    def make_talker(self, i: int):
        """Robot i's (talker, fusion)."""
        raise NotImplementedError

    def post(self, i: int, t: float, step: int) -> None:
        """Robot i puts this step's messages on its radio queue."""
        self.talkers[i].step(t)

    def after_step(self, t: float, step: int) -> None:
        ep = self.ep
        with ep.prof.stage("events_codec"):
            for i, a in enumerate(ep.agents):
                if a.alive:
                    self.post(i, t, step)
        positions = np.array([rb.true_pose()[:2] for rb in ep.robots])
        with ep.prof.stage("channel"):
            delivered = self.radio.step(step, positions)
        with ep.prof.stage("fusion"):
            for receiver, sender, msg in delivered:
                self.hear(receiver, sender, msg, t)

    def hear(self, receiver: int, sender: int, msg, t: float) -> None:
        if self.ep.agents[receiver].alive:
            self.fusions[receiver].apply(sender, msg, t)

    def comm_bits(self) -> int:
        return int(self.radio.bits_sent)
