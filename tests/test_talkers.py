"""Both talkers send a heartbeat every comms.heartbeat_s, naming the current target: the soft
state that lets a receiver correct a claim or release it never heard."""
from types import SimpleNamespace

import numpy as np
import pytest

from testbed.comms.messages import Heartbeat
from testbed.comms.radio import Radio
from testbed.comms.talkers import RawTalker, SemanticTalker
from testbed.config import load
from testbed.sensors.camera_model import Intrinsics


class Agent(SimpleNamespace):
    fix_shift = (0.0, 0.0)

    def pose_cov(self):
        return np.eye(3) * 0.01

    def busy(self):
        return self.target is not None

    def take_status_news(self):
        return []

    def take_touched(self):
        return []


class RecordingRadio(Radio):
    def __init__(self, cfg, fifo):
        super().__init__(cfg, 1, np.random.default_rng(0), fifo)
        self.posted = []

    def post(self, robot, msg, events, key=None, tag=None):
        self.posted.append(msg)
        super().post(robot, msg, events, key, tag)


def heartbeats(talker, radio, agent, steps):
    out = []
    for t in range(steps):
        agent.target = 7 if t >= 3 else None
        if isinstance(talker, RawTalker):
            talker.step(float(t), t)
        else:
            talker.step(float(t))
        out += [(t, m.target) for m in radio.posted if isinstance(m, Heartbeat)]
        radio.posted.clear()
    return out


@pytest.mark.parametrize("kind", ["raw", "semantic"])
def test_heartbeats_every_period_name_the_target(kind):
    cfg = load("small", overrides=["comms.heartbeat_s=5"])
    agent, radio = Agent(id=0, pose=(1.0, 1.0, 0.0), target=None, goal=None), RecordingRadio(cfg, kind == "raw")
    if kind == "raw":
        talker = RawTalker(agent, radio, cfg, Intrinsics.from_fov(128, 96, 60.0))
    else:
        talker = SemanticTalker(agent, radio, cfg)
    sent = heartbeats(talker, radio, agent, 16)
    # the semantic talker also speaks when its intent changes (busy at t=3)
    expected = [(0, -1), (5, 7), (10, 7), (15, 7)] if kind == "raw" else [(0, -1), (3, 7), (8, 7), (13, 7)]
    assert sent == expected
