"""channel.backend=ns3: episodes run on ns-3's 802.11, every packet's fate is ns-3's, the same
seed gives the same metrics, and a saturated 6-node channel agrees with ns-3's own counters."""
from collections import Counter

import numpy as np
import pyarrow.parquet as pq
import pytest

from testbed import config, preflight
from testbed.comms import ns3_channel
from testbed.comms.codec import encode
from testbed.comms.messages import Claim, EdgeMask, Header, Heartbeat, SemanticUpdate, StatusChange
from testbed.comms.ns3_channel import access_category, available, scheduler_config
from testbed.comms.ns3_obstacles import blocking_rects, crossings
from testbed.benchmarks.ns3_saturation import saturate
from testbed.comms.settings import ChannelConfig
from testbed.errors import ConfigError
from testbed.runner import run_to_dir
from testbed.types import Status
from conftest import what_it_computed

needs_ns3 = pytest.mark.skipif(not available(), reason="ns-3's Python bindings are not installed "
                                                       "(pip install 'testbed[ns3]')")
NS3_OUTCOME = ("delivered", "lost:phy-", "lost:mac-", "lost:blackout")
UDP_IP_LLC = 8 + 20 + 8    # what MacRx counts on top of a datagram's payload



def test_message_classes_map_to_edca_access_categories():
    h = Header(0, 1, 0.0)
    assert access_category(encode(Claim(h, 5, 0, 0.0, 1.0))) == "AC_VO"
    assert access_category(encode(StatusChange(h, 5, Status.CARRIED, 0, 0.0, 1, 2, 0))) == "AC_VO"
    assert access_category(encode(SemanticUpdate(h))) == "AC_VI"           # objects (poses) only
    mask = EdgeMask(np.ones((8, 8), bool), 0.1)
    assert access_category(encode(SemanticUpdate(h, edges=mask))) == "AC_BE"
    assert access_category(encode(Heartbeat(h))) == "AC_BK"


def test_scheduler_budget_is_the_phy_rate_and_packets_fit_a_frame():
    cfg = scheduler_config(ChannelConfig(backend="ns3"), step_s=0.5)
    assert cfg.bmax_bits == 500_000 and cfg.mtu_bytes == ChannelConfig().ns3_mtu_bytes
    assert scheduler_config(ChannelConfig(backend="ns3", mtu_bytes=100), 1.0).mtu_bytes == 100


def test_rate_must_belong_to_the_standard():
    with pytest.raises(ValueError, match="not a 802.11b rate"):
        ChannelConfig(ns3_standard="802.11b", ns3_rate="OfdmRate6Mbps")


def test_ns3_backend_without_ns3_fails_before_writing(monkeypatch, tmp_path):
    monkeypatch.setattr(ns3_channel, "available", lambda: False)
    cfg = config.load("small", overrides=["perception.mode=ideal", "channel.backend=ns3"], mode="raw")
    with pytest.raises(ConfigError, match=r"pip install 'testbed\[ns3\]'"):
        preflight.check_run(cfg, tmp_path / "out")
    assert not (tmp_path / "out").exists()


@needs_ns3
def test_saturated_channel_matches_ns3_counters():
    ch, recs, got = saturate(6)
    n = 6
    assert all(rec.settled for rec, _ in recs) and ch.pending() == 0
    outcomes = Counter(o for rec, _ in recs for o in rec.outcome.values())
    assert all(o.startswith(NS3_OUTCOME) for o in outcomes)
    b = ch.bridge
    # every packet went to the MAC; each receiver got what ns-3's MAC passed up, no more
    assert sum(int(x) for x in b.macTx) == len(recs)
    for r in range(n):
        mine = [len(p) for rec, p in recs if rec.outcome.get(r) == "delivered"]
        arrived = [len(d) for rcv, _, d in got if rcv == r]
        assert len(mine) == len(arrived) == int(b.macRxFrames[r])
        assert sum(arrived) + UDP_IP_LLC * len(arrived) == int(b.macRxBytes[r])   # per-node throughput
    fraction = outcomes["delivered"] / sum(outcomes.values())
    assert fraction == pytest.approx(sum(int(x) for x in b.macRxFrames) / ((n - 1) * len(recs)))
    # what arrived is exactly what was sent, by whom
    sent = {(rec.sender, p) for rec, p in recs}
    assert all((s, d) in sent for _, s, d in got)
    assert fraction < 0.95                    # 6 raw streams do not fit the default channel
    assert any(o.startswith("lost:phy-") for o in outcomes)


@needs_ns3
def test_four_raw_streams_fit_and_same_seed_same_fates():
    _, a, _ = saturate(4, steps=3)
    _, b, _ = saturate(4, steps=3)
    fates = [rec.outcome for rec, _ in a]
    assert fates == [rec.outcome for rec, _ in b]
    delivered = sum(o == "delivered" for f in fates for o in f.values())
    assert delivered / sum(len(f) for f in fates) > 0.97


@needs_ns3
@pytest.mark.parametrize("mode", ["raw", "semantic"])
def test_episode_on_ns3_logs_ns3_fates(tmp_path, mode):
    cfg = config.load("small", overrides=["perception.mode=ideal", "run.max_steps=20", "channel.backend=ns3"],
                      mode=mode, robots=3)
    m = run_to_dir(cfg, tmp_path / "a", plot=False)
    rows = pq.read_table(tmp_path / "a" / "packets.parquet").to_pydict()
    sent = [o for o, r in zip(rows["outcome"], rows["receiver"]) if r >= 0]
    assert sent and all(o.startswith(NS3_OUTCOME) for o in sent)
    assert "delivered" in sent
    assert set(rows["kind"]) >= ({"raw"} if mode == "raw" else {"semantic"})
    if mode == "raw":                         # same seed, same metrics (ns-3 seeded from the run)
        assert what_it_computed(run_to_dir(cfg, tmp_path / "b", plot=False)) == what_it_computed(m)


@needs_ns3
def test_a_newer_channel_ends_the_older_one():
    old = ns3_channel.Ns3Channel(ChannelConfig(backend="ns3"), 2, np.random.default_rng(0), 1.0)
    ns3_channel.Ns3Channel(ChannelConfig(backend="ns3"), 2, np.random.default_rng(0), 1.0)
    with pytest.raises(RuntimeError, match="ended by a newer one"):
        old.deliver(1)


@needs_ns3
def test_priorities_reach_their_edca_queues():
    ch = ns3_channel.Ns3Channel(ChannelConfig(backend="ns3"), 2, np.random.default_rng(0), 1.0)
    h = Header(0, 1, 0.0)
    for packet in (encode(Claim(h, 5, 0, 0.0, 1.0)), encode(Heartbeat(h))):
        for _ in range(3):
            ch.bridge.Send(0, packet, ns3_channel.USER_PRIORITY[access_category(packet)], 0)
    ch.bridge.RunUntil(1000)                  # handed over, at most one frame on the air yet
    queued = {ac: ch.queued_frames(0, ac) for ac in ns3_channel.AC_INDEX}
    assert queued["AC_VI"] == queued["AC_BE"] == 0
    assert queued["AC_VO"] >= 2 and queued["AC_BK"] >= 2


def test_crossings_count_the_rectangles_between_each_pair():
    rects = np.array([[1, -1, 2, 1], [3, -1, 4, 1]], float)
    p = np.array([[0, 0], [5, 0], [0, 5], [1.5, 0.5]])
    c = crossings(p, rects)
    assert (c == c.T).all() and (np.diag(c) == 0).all()
    assert c[0, 1] == 2            # through both
    assert c[0, 2] == 0            # beside them
    assert c[0, 3] == 1            # ends inside the first
    assert c[1, 2] == 1            # touches the second's corner (4, 1)
    vertical = crossings(np.array([[1.5, -3], [1.5, 3], [2.5, -3], [2.5, 3]]), rects)   # dx = 0
    assert vertical[0, 1] == 1 and vertical[2, 3] == 0


def test_only_boxes_above_the_antennas_block():
    from testbed.config import Box
    boxes = [Box(x=0, y=0, sx=2, sy=1, height=2.0, kind="shelf"), Box(x=5, y=0, sx=1, sy=1, height=0.2, kind="pallet")]
    assert blocking_rects(boxes, 0.3).tolist() == [[-1.0, -0.5, 1.0, 0.5]]
    assert blocking_rects([], 0.3).shape == (0, 4)


@needs_ns3
def test_a_link_through_a_shelf_loses_more_than_one_in_the_open():
    from testbed.config import Box
    shelf = Box(x=0, y=0, sx=1, sy=4, height=2.0, kind="shelf")     # between robots 0 and 1 only
    cfg = ChannelConfig(backend="ns3", ns3_obstacle_loss_db=6.9)
    ch = ns3_channel.Ns3Channel(cfg, 4, np.random.default_rng(0), 1.0, obstacles=[shelf])
    ch.begin_step(1, [[-3, 0], [3, 0], [-3, 10], [3, 10]])        # two pairs 6 m apart, one through it
    blocked, open_air = ch.bridge.RxPowerDbm(0, 1, 16.0), ch.bridge.RxPowerDbm(2, 3, 16.0)
    assert blocked == pytest.approx(open_air - 6.9)
    ch.begin_step(2, [[-3, 0], [3, 0], [-3, 10], [3, 10.5]])       # nothing changed between 0 and 1
    assert ch.bridge.RxPowerDbm(1, 0, 16.0) == pytest.approx(blocked)
    ch.begin_step(3, [[-3, 6], [3, 6], [-3, 10], [3, 10]])        # 0 and 1 moved past the shelf
    assert ch.bridge.RxPowerDbm(0, 1, 16.0) == pytest.approx(open_air)


@needs_ns3
def test_obstacle_loss_off_builds_the_channel_as_before():
    ch = ns3_channel.Ns3Channel(ChannelConfig(backend="ns3"), 2, np.random.default_rng(0), 1.0,
                                obstacles=[])
    assert ch._rects is None and np.isnan(ch.bridge.RxPowerDbm(0, 1, 16.0))


@needs_ns3
def test_every_node_moves_at_a_step_without_sends():
    ch = ns3_channel.Ns3Channel(ChannelConfig(backend="ns3"), 2, np.random.default_rng(0), 1.0)
    ch.begin_step(1, [[0, 0], [1, 0]])
    ch.deliver(1)
    ch.begin_step(2, [[4, 2], [1, 5]])        # nobody sends this step
    assert [float(ch.bridge.Position(i).x) for i in range(2)] == [4.0, 1.0]
    assert [float(ch.bridge.Position(i).y) for i in range(2)] == [2.0, 5.0]
