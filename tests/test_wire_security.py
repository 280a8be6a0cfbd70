"""The wire with the default configuration: every forgery refused and counted, genuine traffic
still accepted after it, decoding bounded, and the team key in no output file."""
import time
import tracemalloc
import zlib

import numpy as np
import pytest

from conftest import what_it_computed
from testbed import config
from testbed.comms import codec
from testbed.comms.codec import CodecError, decode, encode
from testbed.comms.forgery import Forger, genuine_fragments, sample_message
from testbed.comms.inbox import Inbox
from testbed.comms.keys import KEY_ENV, key_source_check, team_key
from testbed.comms.messages import FORMAT_VERSION, Claim, Header
from testbed.comms.settings import CommsConfig

KEY = b"0123456789abcdef-team"


def default_inbox(me=0, n=3, key=KEY):
    return Inbox.from_config(CommsConfig(), me, n, key)


def claim(robot, seq, key=KEY):
    return encode(Claim(Header(robot, seq, 1.0), 5, robot, 1.0, 2.0), key)


def test_authentication_is_on_by_default_and_the_window_is_64():
    cc = CommsConfig()
    assert cc.authenticate and cc.hmac_bytes == 8 and cc.replay_window == 64


@pytest.mark.parametrize("kind,reason", [("wrong-key", "hmac"), ("untagged", "untagged"), ("foreign-id", "foreign")])
def test_forgeries_are_refused_with_their_reason(kind, reason):
    inbox = default_inbox()
    forger = Forger(np.random.default_rng(1), 3, 0, KEY)
    for _ in range(20):
        assert inbox.receive(0, forger.forge(kind)) is None
    assert inbox.rejected == {reason: 20}


def test_foreign_ids_outside_the_team_and_the_receivers_own():
    inbox = default_inbox(me=1, n=2)
    assert inbox.receive(0, claim(200, 1)) is None and inbox.receive(0, claim(1, 1)) is None
    assert inbox.rejected["foreign"] == 2
    assert inbox.receive(0, claim(0, 1)) is not None


def test_a_far_future_sequence_number_does_not_block_the_sender():
    inbox = default_inbox()
    forger = Forger(np.random.default_rng(2), 3, 0, KEY)
    for _ in range(10):
        assert inbox.receive(0, forger.forge("far-future")) is None
    assert sum(inbox.rejected.values()) == 10
    got = [inbox.receive(0, claim(1, seq)) for seq in range(1, 101)]
    assert all(m is not None for m in got)                # all 100 genuine packets of robot 1


def test_replays_are_refused_and_the_window_slides():
    inbox = default_inbox()
    packets = [claim(2, seq) for seq in range(1, 200)]
    for p in packets[:100]:
        assert inbox.receive(0, p) is not None
    for p in packets[:100]:                               # every one again: inside or below the window
        assert inbox.receive(0, p) is None
    assert inbox.rejected == {"replay": 100}
    assert inbox.receive(0, claim(2, 151)) is not None       # a jump ahead, then late ones
    assert inbox.receive(0, claim(2, 121)) is not None and inbox.receive(0, claim(2, 121)) is None
    assert inbox.receive(0, claim(2, 100)) is None           # inside the window, seen before
    assert inbox.receive(0, claim(2, 101)) is not None       # inside the window, never seen
    assert inbox.receive(0, claim(2, 151 - 64)) is None      # 64 below the highest: out of the window
    assert inbox.rejected == {"replay": 103}


def test_a_forged_fragment_cannot_spoil_a_genuine_message():
    rng = np.random.default_rng(3)
    inbox = default_inbox()
    frags = genuine_fragments(rng, 1, 7, msg_id=42, key=KEY)
    assert len(frags) >= 5
    forger = Forger(rng, 3, 0, KEY)
    got = []
    for i, f in enumerate(frags):
        if i == 2:                                        # same sender and message id, another count
            assert inbox.receive(0, forger.forge("forged-fragment", frags)) is None
        got.append(inbox.receive(0, f))
    assert got[-1] is not None and got[-1].header.seq == 7 and all(g is None for g in got[:-1])
    assert sum(inbox.rejected.values()) == 1
    for f in frags[:2]:                                   # its fragments replayed after delivery
        assert inbox.receive(1, f) is None
    assert inbox.rejected["replay"] == 2


def test_reassembly_is_bounded_in_count_and_age():
    inbox = Inbox(0, 3, KEY, max_messages=4, timeout_steps=5)
    rng = np.random.default_rng(4)
    for msg_id in range(10):                              # ten messages, each missing its last piece
        for f in genuine_fragments(rng, 1 + msg_id % 2, 100 + msg_id, msg_id, KEY)[:-1]:
            inbox.receive(0, f)
    assert len(inbox.fragments._pending) == 4 and inbox.rejected["evicted"] == 6
    inbox.receive(10, claim(1, 1000))
    assert not inbox.fragments._pending and inbox.rejected["expired"] == 4


def bomb(side=32768, key=None) -> bytes:
    """A CRC-valid semantic update declaring a side x side edge mask with one set cell."""
    gaps = zlib.compress(codec._planes(np.array([5]), codec._nbytes(side * side - 1)), 9)
    edges = codec._EDGES.pack(side, side, 0.05, 0, 0, 0) + codec._SECTION.pack(codec.FILTERED, len(gaps)) + gaps
    body = (codec._enc_header(Header(1, 1, 0.0)) + bytes([1]) + edges + bytes(2))
    data = codec._PRELUDE.pack(FORMAT_VERSION, codec.TYPE_SEMANTIC, 8 if key else 0) + body
    if key:
        data += codec._tag(key, data, 8)
    return data + codec._CRC.pack(zlib.crc32(data))


@pytest.mark.parametrize("key", [None, KEY])
def test_the_84_byte_bomb_is_refused_fast_and_small(key):
    packet = bomb(key=key)
    assert len(packet) == 84 + (8 if key else 0)
    tracemalloc.start()
    with pytest.raises(CodecError) as e:
        decode(packet, key)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert e.value.reason == "oversized" and peak < 64 << 20
    times = []
    for _ in range(5):                                  # the median: a busy machine may stall one try
        t0 = time.perf_counter()
        with pytest.raises(CodecError):
            decode(packet, key)
        times.append(time.perf_counter() - t0)
    assert sorted(times)[2] < 0.010
    inbox = default_inbox(key=KEY)
    assert inbox.receive(0, packet) is None and inbox.rejected["oversized" if key else "untagged"] == 1


def test_a_mask_declared_at_the_bound_decodes_under_64_mib():
    side = int((8 * codec.MAX_PACKET_BYTES) ** 0.5)       # the largest mask a compressed section may declare
    tracemalloc.start()
    m = decode(bomb(side))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert m.edges.mask.sum() == 1 and peak < 64 << 20


def test_encoder_keeps_to_the_decoders_bounds():
    rng = np.random.default_rng(5)
    m = sample_message(rng, 1, 1)
    with pytest.raises(CodecError):
        encode(m, KEY, max_bytes=16)
    from testbed.comms.messages import Anchors, SemanticUpdate
    many = SemanticUpdate(Header(1, 2, 0.0), None, Anchors(rng.uniform(0, 5, (200, 3)), rng.random(200)))
    with pytest.raises(CodecError):                        # 200 anchors x 32 decoded bytes > 4,096
        encode(many, KEY, max_bytes=4096)
    assert decode(encode(many, KEY, max_bytes=8192), KEY, max_bytes=8192) == decode(encode(many, KEY), KEY)


def test_the_team_key_comes_from_the_file_then_the_environment_then_chance(tmp_path, monkeypatch):
    monkeypatch.delenv(KEY_ENV, raising=False)
    a, b = team_key(), team_key()
    assert a != b and len(a) == 32
    monkeypatch.setenv(KEY_ENV, "environment-key-0123")
    assert team_key() == b"environment-key-0123"
    f = tmp_path / "team.key"
    f.write_bytes(b"file-key-0123456789\n")
    assert team_key(str(f)) == b"file-key-0123456789"


def test_bad_key_sources_and_a_key_in_the_config_are_config_errors(tmp_path, monkeypatch):
    monkeypatch.delenv(KEY_ENV, raising=False)
    short = tmp_path / "short.key"
    short.write_bytes(b"abc")
    for overrides in ([f"comms.key_file={tmp_path / 'missing.key'}"], [f"comms.key_file={short}"],
                      ["comms.hmac_key=secret"]):
        with pytest.raises(config.ConfigError) as e:
            config.load("small", overrides=overrides)
        assert "\n" not in str(e.value)
    monkeypatch.setenv(KEY_ENV, "short")
    with pytest.raises(ValueError, match=KEY_ENV):
        key_source_check()
    with pytest.raises(ValueError, match=KEY_ENV):
        team_key()
    monkeypatch.delenv(KEY_ENV)
    assert config.load("small", overrides=["comms.hmac_key="]).comms.hmac_key == ""   # old config files load
    assert "hmac_key" not in config.dump(config.load("small"))


def test_the_key_changes_no_metric_and_reaches_no_output_file(tmp_path, monkeypatch):
    from testbed.runner import run_to_dir

    cfg = config.load("small", overrides=["perception.mode=ideal"], mode="semantic", seed=0, max_steps=10)
    secret = "a-distinctive-team-key-7f3a9c"
    monkeypatch.setenv(KEY_ENV, secret)
    with_env = run_to_dir(cfg, tmp_path / "env", plot=False)
    monkeypatch.delenv(KEY_ENV)
    per_run = run_to_dir(cfg, tmp_path / "random", plot=False)   # a fresh random key
    with_env, per_run = what_it_computed(with_env), what_it_computed(per_run)
    assert with_env == per_run and with_env["comm_bits"] > 0
    for f in (tmp_path / "env").rglob("*"):
        if f.is_file():
            assert secret.encode() not in f.read_bytes(), f.name
