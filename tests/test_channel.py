"""Channel: loss statistics match their models, latency and blackouts, corrupt copies rejected."""
import numpy as np
import pytest

from testbed.comms.channel import Channel, bit_error_rate, packet_error_rate
from testbed.comms.codec import CodecError, decode, encode
from testbed.comms.messages import Claim, Header
from testbed.comms.settings import ChannelConfig

PACKET = encode(Claim(Header(0, 1, 0.0), 5, 0, 0.0, 1.0))


def channel(n=2, seed=0, step_s=1.0, **kw):
    return Channel(ChannelConfig(**kw), n, np.random.default_rng(seed), step_s)


def losses(ch, n_packets, sender=0, receiver=1, positions=None):
    out = np.empty(n_packets, bool)
    for i in range(n_packets):
        rec = ch.send(i, sender, PACKET, positions)
        out[i] = rec.outcome[receiver].startswith("lost")
    ch.deliver(n_packets)
    return out


def test_no_loss_delivers_to_every_other_robot():
    ch = channel(n=4, loss_model="none", loss=0.9)
    ch.send(0, 2, PACKET)
    got = ch.deliver(0)
    assert sorted(r for r, _, _ in got) == [0, 1, 3]
    assert all(s == 2 and d == PACKET for _, s, d in got)
    assert ch.records[0].row()["delivered"] == 3 and ch.records[0].kind == "claim"


def test_bernoulli_loss_rate_and_independent_receivers():
    ch = channel(n=3, loss=0.2)
    lost = np.array([[o.startswith("lost") for o in ch.send(i, 0, PACKET).outcome.values()] for i in range(20_000)])
    assert abs(lost.mean() - 0.2) < 0.01
    assert abs((lost[:, 0] & lost[:, 1]).mean() - 0.04) < 0.006     # each receiver draws its own


def test_gilbert_elliott_steady_state_and_burst_length():
    p, r = 0.05, 0.4
    lost = losses(channel(loss_model="gilbert-elliott", ge_p=p, ge_r=r), 100_000)
    assert abs(lost.mean() - p / (p + r)) < 0.01
    edges = np.diff(np.concatenate([[0], lost.astype(np.int8), [0]]))
    bursts = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    assert abs(bursts.mean() - 1 / r) < 0.15


def test_gilbert_elliott_with_lossy_good_state():
    p, r, lg, lb = 0.25, 0.5, 0.1, 1.0
    lost = losses(channel(loss_model="gilbert-elliott", ge_p=p, ge_r=r, ge_loss_good=lg, ge_loss_bad=lb), 50_000)
    pi_bad = p / (p + r)
    assert abs(lost.mean() - (pi_bad * lb + (1 - pi_bad) * lg)) < 0.015


def test_range_model_per_follows_distance():
    cfg = ChannelConfig(loss_model="range")
    assert bit_error_rate(1.0, cfg) < 1e-12 and bit_error_rate(100.0, cfg) > 0.1
    assert packet_error_rate(5, 1000, cfg) < packet_error_rate(30, 1000, cfg) < packet_error_rate(30, 10_000, cfg)
    # find a distance with a middling PER for this packet and check the measured rate
    bits = 8 * len(PACKET)
    d = next(d for d in np.arange(10, 60, 0.25) if packet_error_rate(d, bits, cfg) > 0.3)
    per = packet_error_rate(d, bits, cfg)
    pos = np.array([[0.0, 0.0], [d, 0.0]])
    lost = losses(channel(loss_model="range"), 10_000, positions=pos)
    assert abs(lost.mean() - per) < 0.03
    assert not losses(channel(loss_model="range"), 500, positions=np.array([[0.0, 0], [3.0, 0]])).any()
    with pytest.raises(ValueError):
        channel(loss_model="range").send(0, 0, PACKET)


def test_bit_errors_flip_bits_and_crc_rejects():
    ch = channel(bit_error_rate=1e-3)
    for i in range(3000):
        ch.send(i, 0, PACKET)
    got = ch.deliver(3000)
    corrupted = [d for _, _, d in got if d != PACKET]
    flips = sum(sum(rec.flips.values()) for rec in ch.records)
    expected = 3000 * 8 * len(PACKET) * 1e-3
    assert abs(flips - expected) < 5 * np.sqrt(expected)
    assert len(corrupted) == sum(1 for rec in ch.records if rec.flips)
    for d in corrupted:
        with pytest.raises(CodecError):
            decode(d)


def test_latency_delivers_in_later_steps():
    ch = channel(latency_s=0.5, step_s=1.0)
    ch.send(0, 0, PACKET)
    assert len(ch.deliver(0)) == 1                       # under a step: same step
    ch = channel(latency_s=2.5, step_s=1.0)
    ch.send(0, 0, PACKET)
    assert ch.deliver(1) == [] and len(ch.deliver(2)) == 1
    # per-bit latency: packets share the air, so the second one waits for the first
    bits = 8 * len(PACKET)
    ch = channel(bitrate_bps=bits / 0.6, step_s=1.0)
    a, b = ch.send(0, 0, PACKET), ch.send(0, 0, PACKET)
    assert (a.due_step, b.due_step) == (0, 1)
    assert ch.send(1, 0, PACKET).due_step == 1           # a new step starts with an empty air


def test_blackout_window():
    ch = Channel(ChannelConfig(blackouts=[(3, 5)]), 2, np.random.default_rng(0), 1.0, blackouts=[(9, 9)])
    delivered = []
    for step in range(12):
        ch.send(step, 0, PACKET)
        delivered += [step] * len(ch.deliver(step))
    assert delivered == [0, 1, 2, 6, 7, 8, 10, 11]
    assert ch.records[4].outcome[1] == "lost:blackout"


def test_same_seed_same_fate():
    def run(seed):
        ch = channel(n=4, seed=seed, loss_model="gilbert-elliott", ge_p=0.2, ge_r=0.3, bit_error_rate=1e-4)
        for i in range(300):
            ch.send(i, i % 4, PACKET)
        return [r.outcome for r in ch.records], ch.deliver(300)
    assert run(7) == run(7)
    assert run(7) != run(8)
