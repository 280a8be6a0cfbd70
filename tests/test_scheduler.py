"""Scheduler: the budget is never exceeded, priority and fairness hold, claims survive."""
import numpy as np
from hypothesis import given, settings, strategies as st

from testbed.comms.codec import decode, encode
from testbed.comms.inbox import Inbox
from testbed.comms.messages import Anchors, Claim, EdgeMask, Header, Heartbeat, SemanticUpdate
from testbed.comms.scheduler import Priority, Scheduler, priority_for
from testbed.comms.settings import ChannelConfig

EVENTS = ["E1", "E3", "claim", "status", "E2", "E4", "raw", "HB"]


def fake_packet(uid: int, cls: int, size: int) -> bytes:
    """Bytes shaped like a packet (type byte at [1]), carrying its id and class."""
    body = bytes([1, 2, 0]) + uid.to_bytes(4, "big") + bytes([cls])
    return body + bytes(max(0, size - len(body)))


def packet_class(pkt: bytes, frag_class: dict) -> int:
    if pkt[1] == 6:                               # a fragment: the class rides in piece 0
        f = decode(pkt)
        if f.index == 0:
            frag_class[(f.robot_id, f.msg_id)] = f.data[7]
        return frag_class[(f.robot_id, f.msg_id)]
    return pkt[7]


ops = st.lists(st.lists(st.tuples(st.integers(0, 3), st.sampled_from(EVENTS), st.integers(8, 3000)), max_size=8),
               min_size=1, max_size=25)


@settings(max_examples=120, deadline=None)
@given(ops, st.sampled_from(["priority", "fifo"]), st.integers(800 * 8, 4000 * 8), st.sampled_from([0, 6000 * 8]))
def test_budget_priority_and_work_conservation(steps, mode, bmax, queue_bits):
    s = Scheduler(bmax, 4, mode, mtu_bytes=1000, queue_bits=queue_bits)
    uid, frag_class, urgent = 0, {}, set()
    done, step = set(), 0
    while step < len(steps) or s.queued():                     # arrivals, then drain
        assert step < 5000
        for robot, ev, size in steps[step] if step < len(steps) else []:
            cls = priority_for(ev)
            s.enqueue(robot, fake_packet(uid, cls, size), ev, tag=uid)
            if cls == Priority.URGENT:
                urgent.add(uid)
            uid += 1
        out = s.schedule(step)
        bits = sum(8 * len(p) for _, p in out)
        assert bits <= bmax
        assert all(len(p) <= 1000 for _, p in out)
        classes = [packet_class(p, frag_class) for _, p in out]
        if mode == "priority":
            assert classes == sorted(classes)
        left = bmax - bits
        for r in range(4):                                    # nothing left behind would fit
            for q in s._q[r]:
                if q:
                    assert 8 * len(q[0].packets[q[0].next]) > left
        done.update(tag for _, tag in s.completed)
        step += 1
    dropped = {tag for _, tag, _ in s.dropped}
    if mode == "fifo":                                        # a full FIFO buffer drops at the tail
        assert {why for _, _, why in s.dropped} <= {"tail-drop"}
        urgent -= dropped
    assert not urgent & dropped                               # priority: claims/statuses never dropped
    assert urgent <= done                                      # ... and all got out
    assert done.isdisjoint(dropped)


def test_priority_order_within_a_step():
    s = Scheduler(10_000 * 8, 1)
    for i, ev in enumerate(["HB", "E4", "E2", "claim", "E1"]):
        s.enqueue(0, fake_packet(i, 0, 50), ev, tag=ev)
    s.schedule(0)
    assert [t for _, t in s.completed] == ["claim", "E1", "E2", "E4", "HB"]


def test_fifo_buffer_drops_arrivals_at_the_tail():
    s = Scheduler(1000 * 8, 1, mode="fifo", queue_bits=2500 * 8)
    for uid in range(4):
        s.enqueue(0, fake_packet(uid, Priority.STRUCTURE, 1000), "raw", tag=uid)
    s.enqueue(0, fake_packet(9, Priority.URGENT, 600), "status", tag=9)   # a claim is not spared
    assert [(tag, why) for _, tag, why in s.dropped] == [(2, "tail-drop"), (3, "tail-drop"), (9, "tail-drop")]


def test_fifo_mode_keeps_arrival_order():
    s = Scheduler(10_000 * 8, 1, mode="fifo")
    for i, ev in enumerate(["raw", "raw", "claim", "HB"]):
        s.enqueue(0, fake_packet(i, 0, 4000), ev, tag=i)
    s.schedule(0)
    assert [t for _, t in s.completed] == [0, 1]              # the claim waits behind raw data
    s.schedule(1)
    assert [t for _, t in s.completed] == [2, 3]


def test_claims_never_dropped_under_overflow():
    s = Scheduler(2000 * 8, 2, queue_bits=5000 * 8)
    for i in range(200):
        s.enqueue(i % 2, fake_packet(i, 0, 900), "claim" if i % 3 == 0 else "E2", tag=i)
    assert s.stats["overflow"] > 0
    sent = set()
    for step in range(200):
        s.schedule(step)
        sent.update(t for _, t in s.completed)
    assert {i for i in range(200) if i % 3 == 0} <= sent
    assert all(tag % 3 for _, tag, _ in s.dropped)


def test_newer_structural_update_supersedes_queued_one():
    s = Scheduler(1000 * 8, 1)
    s.enqueue(0, fake_packet(0, 2, 3000), "E4", tag="old")      # 4 fragments
    s.schedule(0)                                                # starts: 1 fragment out
    s.enqueue(0, fake_packet(1, 2, 3000), "E4", tag="mid")
    s.enqueue(0, fake_packet(2, 2, 3000), "E4", tag="new")       # mid never started: superseded
    s.enqueue(0, fake_packet(3, 0, 100), "E1", tag="e1")
    s.enqueue(0, fake_packet(4, 0, 100), "E1", tag="e1b")        # urgent: never superseded
    assert [t for _, t, why in s.dropped] == ["mid"]
    sent = []
    for step in range(1, 20):
        s.schedule(step)
        sent += [t for _, t in s.completed]
    assert sent == ["e1", "e1b", "old", "new"]


def test_separate_keys_do_not_supersede_each_other():
    s = Scheduler(100 * 8, 1)
    s.enqueue(0, fake_packet(0, 2, 90), "E4", tag="edges", key="edges")
    s.enqueue(0, fake_packet(1, 2, 90), "E4", tag="anchors", key="anchors")
    s.enqueue(0, fake_packet(2, 3, 90), "HB", tag="hb1")
    s.enqueue(0, fake_packet(3, 3, 90), "HB", tag="hb2")
    assert [t for _, t, _ in s.dropped] == ["hb1"]


def test_round_robin_is_fair():
    s = Scheduler(2 * 100 * 8, 3)                                # two packets a step, three robots
    for r in range(3):
        for i in range(100):
            s.enqueue(r, fake_packet(i, 1, 100), "E2", tag=r)
    counts = [0, 0, 0]
    for step in range(30):
        for r, _ in s.schedule(step):
            counts[r] += 1
    assert max(counts) - min(counts) <= 1 and sum(counts) == 60


def test_fragmented_semantic_update_reassembles_at_receiver():
    rng = np.random.default_rng(3)
    m = SemanticUpdate(Header(1, 42, 2.0), EdgeMask(rng.random((256, 256)) < 0.5, 0.05),
                       Anchors(rng.uniform(0, 20, (1200, 3)), rng.random(1200)))
    packet = encode(m, key=b"k")
    s = Scheduler(20_000, 2, key=b"k")                           # 2,500 bytes a step
    s.enqueue(1, packet, "E4", tag="m")
    s.enqueue(0, encode(Claim(Header(0, 1, 2.0), 5, 0, 2.0, 1.0), key=b"k"), "claim", tag="c")
    inbox = Inbox(2, 3, key=b"k")     # robot 2 hears robots 0 and 1
    got, steps, fragments = [], 0, 0
    while s.queued():
        out = s.schedule(steps)
        assert sum(8 * len(p) for _, p in out) <= 20_000
        fragments += sum(p[1] == 6 for _, p in out)
        got += [x for _, p in out if (x := inbox.receive(steps, p)) is not None]
        steps += 1
    assert steps > 6 and fragments == -(-len(packet) // (2500 - 15 - 8))   # really split over steps
    assert isinstance(got[0], Claim)
    assert got[1] == decode(packet, key=b"k")


def test_from_config_and_heartbeat_supersede():
    s = Scheduler.from_config(ChannelConfig(bmax_bits=8000, mtu_bytes=500), 2)
    assert s.max_bytes == 500
    for i in range(3):
        s.enqueue(0, encode(Heartbeat(Header(0, i, float(i)))), "HB", tag=i)
    assert s.queued() == 1 and [t for _, t, _ in s.dropped] == [0, 1]
