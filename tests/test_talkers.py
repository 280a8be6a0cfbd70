"""Both talkers send a heartbeat every comms.heartbeat_s, naming the current target: the soft
state that lets a receiver correct a claim or release it never heard."""
from types import SimpleNamespace

import numpy as np
import pytest

from testbed.comms.codec import on_anchor_grid
from testbed.comms.messages import Heartbeat
from testbed.comms.radio import Radio
from testbed.comms.talkers import RawTalker, SemanticTalker
from testbed.config import load
from testbed.sensors.camera_model import Intrinsics


class Agent(SimpleNamespace):
    fix_shift = (0.0, 0.0)
    state = "fetch"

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


def _structural(radio):
    return [m for m in radio.posted if getattr(m, "edges", None) is not None]


def _wall_scene(cfg):
    """A semantic talker on a recording radio, 600 edge cells (over delta_e) and 20 anchors."""
    agent = Agent(id=0, pose=(1.0, 1.0, 0.0), target=None, goal=None)
    radio = RecordingRadio(cfg, False)
    cell = cfg.perception.edge_cell_m
    rows = np.arange(600)
    wall = np.c_[0.3 + cell * (rows % 60 + 0.5), 0.3 + cell * (rows // 60 + 0.5)]
    points = np.c_[0.2 + 0.3 * np.arange(20), np.full(20, 2.0), np.full(20, 0.5)]
    return SemanticTalker(agent, radio, cfg), radio, wall, points


def test_a_structural_update_on_the_way_is_not_sent_again():
    """What a robot sees again while its structural update waits to go out is not news: made
    pending again it would go out twice (a fifth of a mission's anchors). A superseded
    update's anchors and cells return to pending."""
    talker, radio, wall, points = _wall_scene(load("small", overrides=["comms.heartbeat_s=100"]))
    conf = np.linspace(0.2, 0.9, 20)

    def see():
        talker.on_edges(wall)
        talker.on_anchors(points, conf)

    see()
    talker.step(0.0)
    first = _structural(radio)
    assert len(first) == 1 and len(first[0].anchors.points) == 20
    see()    # the update is still queued
    assert not talker.pending_cells and not talker.pending_anchors
    radio.step(0, np.zeros((1, 2)))
    see()
    talker.step(1.0)
    assert len(_structural(radio)) == 1 and not talker.pending_anchors

    # a newer update supersedes a queued one: the older one's content goes out again
    radio.posted.clear()
    talker.on_edges(wall + 2.0)
    talker.on_anchors(points + (0.0, 3.0, 0.0), conf)
    talker.step(2.0)
    talker.on_edges(wall + (2.0, 4.0))
    talker.step(3.0)     # supersedes the update of t=2 before it went out
    assert radio.scheduler.stats["superseded"] == 1
    talker.step(4.0)     # reads the drop: its cells and anchors are pending, and over delta_e
    again = _structural(radio)[-1]
    assert len(again.anchors.points) == 20 and again.edges.mask.sum() == 600


def test_edges_and_anchors_a_teammate_sent_are_not_news():
    cfg = load("small")
    talker, radio, wall, points = _wall_scene(cfg)
    talker.heard_edges(wall[:550])
    talker.heard_anchors(on_anchor_grid(points[:15], cfg.comms.anchor_step_m))   # as decoded
    talker.on_edges(wall)
    talker.on_anchors(points, np.full(20, 0.5))
    assert len(talker.pending_cells) == 50 and len(talker.pending_anchors) == 5
    talker.step(0.0)      # 50 new cells of 65,536 are under delta_e: nothing structural goes out
    assert not _structural(radio)
