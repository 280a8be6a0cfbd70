"""Codec: bit-exact round trips, honest sizes, and nothing but CodecError on bad bytes."""
import math
import zlib

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra import numpy as hnp

from testbed.comms import codec
from testbed.comms.codec import (CodecError, anchor_layout, decode, encode, message_kind_bits, packet_kind,
                                 split_packet)
from testbed.comms.inbox import Inbox, ReplayFilter
from testbed.comms.messages import (Anchors, Claim, EdgeMask, Fragment, Header, Heartbeat,
                                    RawPayload, SemanticUpdate, StatusChange)
from testbed.types import Entity, Status

finite = st.floats(-1e4, 1e4, allow_nan=False)
small = st.floats(-300, 300, allow_nan=False)
unit = st.floats(0, 1)
u32 = st.integers(0, 2**32 - 1)


@st.composite
def headers(draw):
    cov = draw(hnp.arrays(np.float64, (3, 3), elements=st.floats(-10, 10)))
    return Header(draw(st.integers(0, 255)), draw(u32), draw(st.floats(0, 1e6)),
                  draw(finite), draw(finite), draw(st.floats(-4, 4)), cov)


@st.composite
def entities(draw):
    return Entity(id=draw(u32), label=draw(st.sampled_from(["red", "green", "blue", "crate", "ä"])),
                  x=draw(small), y=draw(small), z=draw(st.floats(-5, 5)),
                  theta=draw(st.floats(-10, 10)), sigma=draw(st.floats(0, 60)),
                  status=draw(st.sampled_from(list(Status))), claimer=draw(st.integers(-1, 62)),
                  stamp=draw(st.floats(0, 1e5)))


@st.composite
def edge_masks(draw):
    shape = draw(st.tuples(st.integers(1, 40), st.integers(1, 40)))
    density = draw(st.sampled_from([0.0, 0.03, 0.5, 1.0]))
    seed = draw(st.integers(0, 2**32 - 1))
    mask = np.random.default_rng(seed).random(shape) < density
    return EdgeMask(mask, draw(st.floats(0.01, 1)), draw(finite), draw(finite), draw(st.floats(-4, 4)))


@st.composite
def anchor_sets(draw):
    n = draw(st.integers(0, 60))
    step = draw(st.sampled_from([0.01, 0.05, 0.1]))
    layout = draw(st.sampled_from([(16, 12, 4), anchor_layout(24), anchor_layout(64)]))
    span = min(step * (2 ** layout[0] - 1), step * (2 ** layout[1] - 1)) * 0.999
    base = draw(hnp.arrays(np.float64, 3, elements=st.floats(-1000, 1000)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    pts = base + rng.uniform(0, span, (n, 3))
    return Anchors(pts, rng.uniform(0, 1, n), step, *layout)


@st.composite
def semantic_updates(draw):
    return SemanticUpdate(draw(headers()), draw(st.none() | edge_masks()), draw(st.none() | anchor_sets()),
                          draw(st.lists(entities(), max_size=8)))


@st.composite
def raw_payloads(draw):
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    if draw(st.booleans()):
        return RawPayload(draw(headers()), cloud=rng.normal(0, 10, (draw(st.integers(0, 50)), 3)))
    h, w = draw(st.integers(1, 12)), draw(st.integers(1, 12))
    return RawPayload(draw(headers()), rng.integers(0, 256, (h, w, 3), dtype=np.uint8),
                      rng.integers(0, 65536, (h, w), dtype=np.uint16), *draw(st.lists(finite, min_size=4, max_size=4)))


messages = st.one_of(
    semantic_updates(),
    st.builds(Claim, headers(), u32, st.integers(0, 255), st.floats(0, 1e6), finite),
    st.builds(StatusChange, headers(), u32, st.sampled_from(list(Status)), st.integers(-1, 254),
              st.floats(0, 1e6), finite, finite, finite, st.sampled_from(["", "red", "blue"]), st.booleans()),
    st.builds(Heartbeat, headers(), st.booleans(), st.integers(-1, 2**32 - 2), st.none() | st.tuples(finite, finite)),
    raw_payloads(),
)


def close(a, b, tol):
    return abs(a - b) <= tol


def check_quantisation(m, d):
    """Decoded values lie within half a quantisation step of the originals."""
    f32 = 1e-3  # float32 relative rounding on values up to 1e4
    h, g = m.header, d.header
    assert (g.robot_id, g.seq) == (h.robot_id, h.seq) and close(g.stamp, h.stamp, 0.0005 + 1e-9)   # ms
    assert all(close(getattr(g, k), getattr(h, k), f32) for k in ("x", "y", "theta"))
    if isinstance(m, SemanticUpdate):
        assert (m.edges is None) == (d.edges is None) and (m.anchors is None) == (d.anchors is None)
        if m.edges is not None:
            assert np.array_equal(d.edges.mask, m.edges.mask)
        if m.anchors is not None:
            a, b = m.anchors, d.anchors
            assert np.abs(b.points - a.points).max(initial=0) <= b.step_m / 2 + 1e-6 * (1 + np.abs(a.points).max(initial=0))
            assert np.abs(b.conf - a.conf).max(initial=0) <= 0.5 / (2 ** a.conf_bits - 1) + 1e-12
        for o, q in zip(m.objects, d.objects, strict=True):
            assert (q.id, q.label, q.status, q.claimer) == (o.id, o.label, o.status, o.claimer)
            assert all(close(getattr(q, k), getattr(o, k), codec.OBJ_STEP_M / 2 + 1e-9) for k in "xyz")
            assert abs((q.theta - o.theta + math.pi) % (2 * math.pi) - math.pi) <= codec.THETA_STEP / 2 + 1e-9
            assert close(q.sigma, max(o.sigma, 0.001), codec.SIGMA_STEP_M / 2 + 1e-9)
    if isinstance(m, RawPayload) and m.rgb is not None:
        assert np.array_equal(d.rgb, m.rgb) and np.array_equal(d.depth_mm, m.depth_mm)
    if isinstance(m, RawPayload) and m.cloud is not None:
        assert np.array_equal(d.cloud, m.cloud.astype(np.float32))


@settings(max_examples=150, deadline=None)
@given(messages, st.booleans(), st.sampled_from([None, b"team-key"]))
def test_every_kind_round_trips_bit_exactly(m, compress, key):
    b = encode(m, key=key, compress=compress)
    d = decode(b, key=key)
    assert type(d) is type(m)
    assert encode(d, key=key, compress=compress) == b        # same bytes again
    assert decode(encode(d, key=key, compress=compress), key=key) == d   # exact on representable values
    check_quantisation(m, d)
    bits = message_kind_bits(m, key=key, compress=compress)
    assert sum(bits.values()) == 8 * len(b)


def sample_update(rng, sparse=True, n_anchors=1200, n_objects=20):
    mask = np.zeros((256, 256), bool)
    if sparse:
        for _ in range(40):
            r, c = rng.integers(0, 256, 2)
            mask[r, c:c + rng.integers(10, 120)] = True
            mask[r:r + rng.integers(10, 120), c] = True
    else:
        mask = rng.random((256, 256)) < 0.5
    pts = rng.uniform((0, 0, 0), (30, 20, 2.5), (n_anchors, 3))
    objs = [Entity(id=(2 << 16) | i, label="red", x=float(rng.uniform(0, 30)), y=float(rng.uniform(0, 20)), z=0.1,
                   theta=0.5, sigma=0.1) for i in range(n_objects)]
    header = Header(2, 1, 3.0, 1.0, 2.0, 0.5, np.eye(3) * 0.01)
    return SemanticUpdate(header, EdgeMask(mask, 0.05, 0.0, 0.0, 0.0), Anchors(pts, rng.uniform(0, 1, n_anchors)), objs)


def test_paper_budgets_edges_1_bit_per_cell_anchors_48_bits():
    m = sample_update(np.random.default_rng(0), sparse=False)
    bits = message_kind_bits(m, compress=False)
    assert bits["edges"] == 8 * 8192 + 8 * (codec._EDGES.size + codec._SECTION.size)
    assert bits["anchors"] == 1200 * 48 + 8 * (codec._ANCHORS.size + codec._SECTION.size)
    assert bits["objects"] == 8 * (2 + 4 + 20 * 20)
    assert sum(bits.values()) == 8 * len(encode(m, compress=False))


def test_compression_only_when_smaller():
    rng = np.random.default_rng(1)
    dense = sample_update(rng, sparse=False)
    sparse = sample_update(rng, sparse=True)
    assert message_kind_bits(dense)["edges"] == message_kind_bits(dense, compress=False)["edges"]
    assert message_kind_bits(sparse)["edges"] < message_kind_bits(sparse, compress=False)["edges"] / 5
    for m in (dense, sparse):
        assert len(encode(m)) <= len(encode(m, compress=False))
        assert np.array_equal(decode(encode(m)).edges.mask, m.edges.mask)


def wall_anchors(rng, n_voxels=300, voxel=0.25):
    """Anchors as the talker sends them: one a voxel, on two walls, sorted by voxel."""
    keys = set()
    while len(keys) < n_voxels:
        along, up = int(rng.integers(0, 120)), int(rng.integers(0, 10))
        keys.add((along, 8, up) if rng.random() < 0.5 else (40, along, up))
    keys = np.array(sorted(keys))
    pts = (keys + rng.uniform(0, 1, keys.shape)) * voxel
    return Anchors(pts, rng.uniform(0.3, 1, len(pts)))


def _encoding_byte(section: bytes, head_size: int) -> int:
    return section[head_size]


def test_filtered_sections_win_on_structured_data_and_decode_exactly():
    rng = np.random.default_rng(4)
    a = wall_anchors(rng)
    filtered = codec._enc_anchors(a, True)
    assert _encoding_byte(filtered, codec._ANCHORS.size) == codec.FILTERED
    plain = codec._anchor_stream(*_offsets_and_conf(a), (16, 12, 4))
    assert len(filtered) < 0.85 * (codec._ANCHORS.size + codec._SECTION.size + len(zlib.compress(plain, 9)))
    mask = np.zeros((256, 256), bool)
    mask[40, 10:200] = mask[30:220, 90] = mask[150, 120:250] = True
    edges = codec._enc_edges(EdgeMask(mask, 0.05), True)
    assert _encoding_byte(edges, codec._EDGES.size) == codec.FILTERED
    assert len(edges) < codec._EDGES.size + codec._SECTION.size + len(zlib.compress(np.packbits(mask).tobytes(), 9))
    m = SemanticUpdate(Header(1, 2, 3.0), EdgeMask(mask, 0.05), a)
    d = decode(encode(m))
    assert np.array_equal(d.edges.mask, mask) and np.abs(d.anchors.points - a.points).max() <= 0.005 + 1e-9
    assert encode(d) == encode(m) and encode(d, compress=False) == encode(m, compress=False)


def _offsets_and_conf(a):
    idx = np.round(a.points / a.step_m).astype(np.int64)
    return idx - idx.min(axis=0), np.round(a.conf * 15).astype(np.int64)


def test_header_covariance_in_float16_saturates():
    cov = np.array([[0.0123, 1e-5, 0.0], [1e-5, 4.5, -0.002], [0.0, -0.002, 1e6]])
    g = decode(encode(Heartbeat(Header(0, 1, 2.0, cov=cov)))).header
    assert np.allclose(g.cov[:2, :2], cov[:2, :2], rtol=1e-3, atol=1e-7)
    assert g.cov[2, 2] == codec.F16_MAX and np.array_equal(g.cov, g.cov.T)


def test_anchor_layouts_and_span_limit():
    assert anchor_layout(48) == (16, 12, 4)
    for total in (24, 32, 48, 64, 96):
        xy, z, c = anchor_layout(total)
        assert 2 * xy + z + c == total
    far = Anchors(np.array([[0.0, 0, 0], [700.0, 0, 0]]), np.array([1.0, 1.0]))
    with pytest.raises(CodecError):
        encode(SemanticUpdate(Header(0, 0, 0.0), anchors=far))
    far.step_m = 0.02   # coarser grid fits
    d = decode(encode(SemanticUpdate(Header(0, 0, 0.0), anchors=far)))
    assert np.abs(d.anchors.points - far.points).max() <= 0.01 + 1e-9


@pytest.mark.parametrize("bad", [
    Claim(Header(0, 0, 0.0), 1, 300, 0.0, 1.0),                     # claimer out of range
    Claim(Header(0, 0, math.nan), 1, 1, 0.0, 1.0),                  # NaN stamp
    Heartbeat(Header(0, -1, 0.0)),                                   # negative seq
    SemanticUpdate(Header(0, 0, 0.0), objects=[Entity(1, "a", 400.0, 0, 0, 0, 0.1)]),   # off the int16 grid
    SemanticUpdate(Header(0, 0, 0.0), edges=EdgeMask(np.zeros((4, 4), np.uint8), 0.1)),  # not bool
    RawPayload(Header(0, 0, 0.0)),                                   # neither image nor cloud
    "not a message",
])
def test_unencodable_messages_raise_codec_error(bad):
    with pytest.raises(CodecError):
        encode(bad)


def test_hmac_wrong_key_missing_key_and_unexpected_tag_rejected():
    m = Claim(Header(1, 5, 2.0), 7, 1, 2.0, 3.5)
    tagged = encode(m, key=b"team")
    assert decode(tagged, key=b"team") == decode(encode(decode(tagged, key=b"team"), key=b"team"), key=b"team")
    for key, packet, why in ((b"other", tagged, "hmac"), (None, tagged, "hmac"), (b"team", encode(m), "untagged")):
        with pytest.raises(CodecError) as e:
            decode(packet, key=key)
        assert e.value.reason == why
    with pytest.raises(CodecError):
        decode(encode(m, key=b"team", hmac_bytes=16), key=b"team", hmac_bytes=8)
    assert len(encode(m, key=b"team", hmac_bytes=16)) == len(encode(m)) + 16


def test_every_single_bit_flip_is_rejected():
    packet = encode(Claim(Header(1, 5, 2.0, 1, 2, 3), 7, 1, 2.0, 3.5), key=b"k")
    arr = np.frombuffer(packet, np.uint8)
    for bit in range(8 * len(packet)):
        flipped = arr.copy()
        flipped[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(CodecError):
            decode(flipped.tobytes(), key=b"k")


def _fix_crc(b: bytearray) -> bytes:
    if len(b) >= 4:
        b[-4:] = zlib.crc32(bytes(b[:-4])).to_bytes(4, "big")
    return bytes(b)


def test_fuzz_100k_mutated_packets_raise_only_codec_error():
    rng = np.random.default_rng(1234)
    h = Header(3, 9, 1.5, 1, 2, 0.3, np.eye(3))
    seeds = [
        encode(sample_update(rng, n_anchors=40, n_objects=3)),
        encode(sample_update(rng, sparse=False, n_anchors=30, n_objects=2), compress=False),
        encode(SemanticUpdate(h, EdgeMask(rng.random((16, 24)) < 0.1, 0.1), Anchors(rng.uniform(0, 5, (20, 3)), rng.random(20)),
                              [Entity(5, "red", 1, 2, 0, 0.1, 0.2)])),
        encode(Claim(h, 7, 3, 1.5, 2.0)),
        encode(StatusChange(h, 7, Status.CARRIED, 3, 1.5, 1, 2, 0, "red")),
        encode(Heartbeat(h, True, 4, (1.0, 2.0))),
        encode(RawPayload(h, rng.integers(0, 255, (6, 8, 3), dtype=np.uint8), rng.integers(0, 9000, (6, 8), dtype=np.uint16), 5, 5, 4, 3)),
        encode(RawPayload(h, cloud=rng.normal(size=(10, 3)))),
        encode(SemanticUpdate(h, EdgeMask(np.eye(24, dtype=bool), 0.1), wall_anchors(rng, 40))),   # filtered sections
        *split_packet(encode(Claim(h, 7, 3, 1.5, 2.0)), 3, 1, 40),
    ]
    kinds = (SemanticUpdate, Claim, StatusChange, Heartbeat, RawPayload, Fragment)
    outcomes = {"ok": 0, "err": 0}
    for i in range(100_000):
        b = bytearray(seeds[i % len(seeds)])
        op = rng.integers(6)
        if op == 0:                                  # flip a few bits
            for _ in range(rng.integers(1, 4)):
                pos = rng.integers(8 * len(b))
                b[pos // 8] ^= 1 << (pos % 8)
        elif op == 1:                                # truncate
            b = b[:rng.integers(len(b))]
        elif op == 2:                                # random bytes
            b = bytearray(rng.integers(0, 256, rng.integers(0, 64), dtype=np.uint8).tobytes())
        elif op == 3:                                # overwrite a (length) field with a big value
            pos = rng.integers(3, max(4, len(b) - 8))
            b[pos:pos + 4] = rng.choice([b"\xff\xff\xff\xff", b"\x00\x00\xff\xff", b"\x7f\xff\x00\x00"])
        elif op == 4:                                # change one byte
            b[rng.integers(len(b))] = rng.integers(256)
        else:                                        # extend with junk
            b += rng.integers(0, 256, rng.integers(1, 16), dtype=np.uint8).tobytes()
        if i % 2:                                    # half pass the CRC: exercises the parser
            b = bytearray(_fix_crc(b))
        try:
            msg = decode(bytes(b))
        except CodecError:
            outcomes["err"] += 1
        else:
            assert isinstance(msg, kinds)
            outcomes["ok"] += 1
    assert outcomes["err"] > 50_000


def test_oversized_and_non_bytes_rejected():
    with pytest.raises(CodecError):
        decode(b"\x00" * (codec.MAX_PACKET_BYTES + 1))
    with pytest.raises(CodecError):
        decode("text")
    with pytest.raises(CodecError):
        decode(None)


def test_replay_filter():
    f = ReplayFilter(window=8)
    assert f.accept(1, 10)
    assert not f.accept(1, 10)                 # duplicate
    assert f.accept(1, 7) and not f.accept(1, 7)   # late but inside the window, once
    assert f.accept(2, 10)                     # other robot, own numbering
    assert f.accept(1, 20)
    assert not f.accept(1, 12)                 # older than the window
    assert f.accept(1, 13) and not f.accept(1, 13)
    assert f.accept(1, 2**32 - 1)              # huge jump: no giant bitmaps
    assert not f.accept(1, 20)


def test_inbox_reassembles_rejects_replays_and_counts():
    rng = np.random.default_rng(5)
    m = sample_update(rng, sparse=False)
    packet = encode(m, key=b"k")
    frags = split_packet(packet, 2, 17, 1500, key=b"k")
    assert len(frags) > 5 and all(len(f) <= 1500 for f in frags)
    assert all(packet_kind(f) == "semantic" for f in frags)
    inbox = Inbox(0, 3, key=b"k")
    got = [inbox.receive(0, f) for f in reversed(frags)]   # any order
    assert all(g is None for g in got[:-1])
    assert got[-1] == decode(packet, key=b"k")
    assert inbox.receive(1, packet) is None                 # same (robot, seq): a replay
    assert inbox.rejected["replay"] == 1
    bad = bytearray(frags[0])
    bad[10] ^= 1
    assert inbox.receive(1, bytes(bad)) is None and inbox.rejected["crc"] == 1
    assert inbox.receive(1, encode(Claim(Header(2, 99, 1.0), 1, 2, 1.0, 1.0), key=b"x")) is None
    assert inbox.rejected["hmac"] == 1


def test_incomplete_fragments_expire():
    inbox = Inbox(0, 2, timeout_steps=3)
    frags = split_packet(encode(RawPayload(Header(1, 1, 0.0), cloud=np.zeros((200, 3)))), 1, 0, 500)
    for f in frags[:-1]:
        assert inbox.receive(0, f) is None
    inbox.receive(10, encode(Heartbeat(Header(1, 2, 1.0))))  # time passes
    assert inbox.receive(10, frags[-1]) is None                # the rest expired
    assert inbox.fragments.expired == 1


def test_reported_sizes():
    """The sizes quoted in the docs, pinned so changes are deliberate."""
    rng = np.random.default_rng(0)
    h = Header(1, 7, 12.5, 3.2, 4.1, 0.3, np.eye(3))
    assert len(encode(Claim(h, 5, 1, 12.5, 4.2))) == 61
    assert len(encode(Heartbeat(h, True, 5))) == 49
    assert len(encode(sample_update(rng), compress=False)) == 7 + 37 + 1 + (25 + 8192) + (28 + 7200) + (2 + 4 + 20 * 20)  # 15,896
    raw = RawPayload(h, np.zeros((72, 96, 3), np.uint8), np.zeros((72, 96), np.uint16), 80, 80, 48, 36)
    assert len(encode(raw)) == 96 * 72 * 5 + 65


def test_the_fix_shift_travels_in_millimetres_modulo_65_m():
    for fx, fy, want in ((0.1234, -2.5, (0.123, -2.5)), (40.0, -33.0, (40.0 - 65.536, -33.0 + 65.536))):
        h = Header(1, 7, 12.5, 3.2, 4.1, 0.3, np.eye(3), fix_x=fx, fix_y=fy)
        got = decode(encode(Heartbeat(h, True, 5))).header
        assert (got.fix_x, got.fix_y) == pytest.approx(want, abs=1e-9)
        assert encode(Heartbeat(got, True, 5)) == encode(Heartbeat(Header(1, 7, 12.5, 3.2, 4.1, 0.3, np.eye(3),
                                                                           fix_x=got.fix_x, fix_y=got.fix_y), True, 5))
