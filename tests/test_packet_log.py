"""packets.parquet: every packet per receiver with its queueing and outcome, every drop at the
queue, and the latency, drop and loss metrics from them."""
import numpy as np
import pyarrow.parquet as pq
import pytest

from testbed import config
from testbed.comms.channel import PacketRecord
from testbed.comms.messages import Claim, Header, RawPayload
from testbed.comms.packet_log import PacketLog, Posted
from testbed.comms.radio import Radio
from testbed.runner import run_to_dir


def _posted(kind="claim", queued=0, nbytes=10):
    return Posted(None, {}, nbytes, kind, queued)


def test_latency_median_drops_and_losses_are_counted():
    log = PacketLog()
    for pid, (queued, due) in enumerate([(0, 1), (0, 3), (2, 3), (5, 9)]):
        rec = PacketRecord(pid, due, 0, "claim", 80, due, outcome={1: "delivered", 2: "lost:loss"})
        log.sent(_posted(queued=queued), rec)
    log.drop(4, 1, _posted("raw", queued=3, nbytes=100), "tail-drop")
    m = log.metrics()
    assert m["comm_latency_steps"] == {"claim": 2.0}          # delays 1, 3, 1, 4: median 2
    assert m["comm_dropped"] == {"tail-drop": 1} and m["comm_lost"] == {"lost:loss": 4}
    rows = log.rows.table().to_pylist()
    assert len(rows) == 9 and rows[-1] == {
        "step": 4, "queued": 3, "sender": 1, "receiver": -1, "pid": -1, "kind": "raw",
        "fragment": False, "bits": 800, "due": -1, "outcome": "dropped:tail-drop"}


def _raw(robot, seq):
    """A 16 x 16 RGB-D frame: 1,280 bytes of pixels."""
    return RawPayload(Header(robot, seq, 0.0), rgb=np.zeros((16, 16, 3), np.uint8),
                      depth_mm=np.zeros((16, 16), np.uint16), fx=10.0, fy=10.0, cx=8.0, cy=8.0)


def test_a_saturated_fifo_radio_logs_queueing_tail_drops_and_the_budget(tmp_path):
    # three robots offer one ~10.5 kbit frame a step each to a 20 kbit channel with a 24 kbit buffer
    cfg = config.load("small", overrides=["channel.bmax_bits=20000", "channel.queue_bits=24000",
                                          "channel.loss=0.2"])
    radio = Radio(cfg, 3, np.random.default_rng(0), fifo=True, log_path=tmp_path / "packets.parquet")
    for step in range(1, 21):
        for robot in range(3):
            radio.post(robot, _raw(robot, step), "raw")
        radio.post(0, Claim(Header(0, 100 + step, 0.0), 5, 0, 0.0, 1.0), "claim")
        radio.step(step, np.zeros((3, 2)))
    radio.log.write(tmp_path / "packets.parquet")
    rows = pq.read_table(tmp_path / "packets.parquet").to_pylist()
    sent = [r for r in rows if r["receiver"] >= 0]
    drops = [r for r in rows if r["receiver"] < 0]
    assert drops and all(r["outcome"] == "dropped:tail-drop" and r["kind"] in ("raw", "claim") for r in drops)
    assert all(r["step"] >= r["queued"] and r["due"] >= r["step"] for r in sent)
    assert max(r["step"] - r["queued"] for r in sent) >= 2          # frames waited in the queue
    on_air = {}
    for r in sent:                                                  # each packet once per receiver
        on_air.setdefault(r["pid"], (r["step"], r["bits"], set()))[2].add(r["receiver"])
    per_step = {}
    for step, bits, receivers in on_air.values():
        per_step[step] = per_step.get(step, 0) + bits
        assert len(receivers) == 2
    assert max(per_step.values()) <= 20000
    m = radio.log.metrics()
    assert m["comm_dropped"]["tail-drop"] == len(drops) == radio.scheduler.stats["tail-drop"]
    assert m["comm_lost"]["lost:loss"] == sum(r["outcome"] == "lost:loss" for r in sent) > 0
    assert m["comm_latency_steps"]["raw"] >= 1.0


@pytest.mark.parametrize("mode", ["semantic", "oracle"])
def test_a_run_folder_has_its_packets_where_there_is_a_radio(tmp_path, mode):
    cfg = config.load("small", overrides=["run.max_steps=8", "perception.mode=ideal"], mode=mode, robots=2)
    out = tmp_path / "run"
    out.mkdir()
    (out / "packets.parquet").write_bytes(b"from an earlier run")
    m = run_to_dir(cfg, out, plot=False)
    if mode == "oracle":
        assert not (out / "packets.parquet").exists() and "comm_latency_steps" not in m
        return
    rows = pq.read_table(out / "packets.parquet").to_pylist()
    assert rows and {r["kind"] for r in rows} >= {"heartbeat"}
    assert sum(r["bits"] for r in rows if r["receiver"] == 0) + sum(
        r["bits"] for r in rows if r["receiver"] == 1) == m["comm_bits"]   # two robots: one copy each
    assert set(m["comm_latency_steps"]) <= {"semantic", "claim", "status", "heartbeat"}


def test_the_report_draws_the_channel_load_of_runs_with_packets(tmp_path):
    from testbed.report import figures as F
    from testbed.report import html

    for mode, robots in (("semantic", 2), ("raw", 3)):
        cfg = config.load("small", overrides=["run.max_steps=6", "perception.mode=ideal"], mode=mode, robots=robots)
        run_to_dir(cfg, tmp_path / mode, plot=False)
    steps, bits = F._air_bits(tmp_path / "raw")
    rows = pq.read_table(tmp_path / "raw" / "packets.parquet").to_pylist()
    assert 2 * bits.sum() == sum(r["bits"] for r in rows if r["receiver"] >= 0)   # three robots: two rows a packet
    assert len(steps) == len(bits) == max(r["step"] for r in rows)
    page = html.build([tmp_path / "semantic", tmp_path / "raw"], tmp_path / "report")
    text = page.read_text()
    assert "Channel load" in text and (page.parent / "channel_load.png").stat().st_size > 1000
    assert "<h2>Channel</h2>" in text
