"""Property tests of the wire (the short version of scripts/fuzz_codec.py): any bytes give a
message or a CodecError; any forgery is refused by a receiver with the default configuration,
and genuine traffic around it still gets through; reassembly stays within its bounds."""
import zlib

import numpy as np
from hypothesis import given, settings, strategies as st

from testbed.comms.codec import CodecError, decode, encode, split_packet
from testbed.comms.forgery import FORGERY_KINDS, Forger, big_update, genuine_fragments, sample_message
from testbed.comms.inbox import Inbox, ReplayFilter
from testbed.comms.settings import CommsConfig

KEY = b"fuzz-team-key-0123456789"
BIG = {r: encode(big_update(np.random.default_rng(r), r, 100), KEY) for r in (1, 2)}   # fragmented messages
seeds = st.integers(0, 2**32 - 1)


def _decodes_or_codec_error(data: bytes, key=None) -> None:
    try:
        decode(data, key)
    except CodecError:
        pass


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300), st.sampled_from([None, KEY]))
def test_random_bytes_give_a_message_or_a_codec_error(data, key):
    _decodes_or_codec_error(data, key)
    _decodes_or_codec_error(data + zlib.crc32(data).to_bytes(4, "big"), key)   # CRC-valid: reaches the parser


@settings(max_examples=300, deadline=None)
@given(seeds, st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 255)), min_size=1, max_size=6),
       st.booleans())
def test_mutated_packets_give_a_message_or_a_codec_error(seed, edits, keyed):
    rng = np.random.default_rng(seed)
    b = bytearray(encode(sample_message(rng, 1, int(rng.integers(1, 1000))), KEY if keyed else None))
    for pos, value in edits:
        b[pos % len(b)] = value
    b[-4:] = zlib.crc32(bytes(b[:-4])).to_bytes(4, "big")
    _decodes_or_codec_error(bytes(b), KEY if keyed else None)


@settings(max_examples=60, deadline=None)
@given(seeds, st.lists(st.sampled_from(FORGERY_KINDS), min_size=1, max_size=12))
def test_every_forgery_is_refused_and_genuine_traffic_still_arrives(seed, kinds):
    rng = np.random.default_rng(seed)
    inbox = Inbox.from_config(CommsConfig(), 0, 3, KEY)
    forger = Forger(rng, 3, 0, KEY)
    seq, accepted = 0, 0
    frags = genuine_fragments(rng, 2, 10_000, 7, KEY)
    for i, kind in enumerate(kinds):
        seq += 1
        genuine = encode(sample_message(rng, 1, seq), KEY)
        forger.heard.append(genuine)
        accepted += inbox.receive(i, genuine) is not None
        before = sum(inbox.rejected.values())
        assert inbox.receive(i, forger.forge(kind, frags)) is None
        assert sum(inbox.rejected.values()) == before + 1, kind
        if i < len(frags):                                  # a fragmented message on its way meanwhile
            accepted += inbox.receive(i, frags[i]) is not None
    rest = [inbox.receive(len(kinds), f) for f in frags[len(kinds):]]
    accepted += sum(m is not None for m in rest)
    assert accepted == len(kinds) + 1                       # every genuine message, the fragmented one too


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 300), max_size=200), st.integers(1, 70))
def test_the_replay_window_accepts_each_number_once_and_nothing_below_it(seqs, window):
    f, seen, hi = ReplayFilter(window), set(), -1
    for s in seqs:
        ok = f.accept(7, s)
        expected = s not in seen and (hi < 0 or s > hi - window)
        assert ok == expected
        if ok:
            seen.add(s)
            hi = max(hi, s)


@settings(max_examples=30, deadline=None)
@given(seeds, st.integers(1, 6), st.integers(1, 8))
def test_reassembly_stays_within_count_and_age(seed, max_messages, timeout):
    rng = np.random.default_rng(seed)
    inbox = Inbox(0, 3, KEY, timeout_steps=timeout, max_messages=max_messages)
    for step in range(12):
        robot = 1 + step % 2
        frags = split_packet(BIG[robot], robot, step, 1200, KEY)
        for f in frags[:int(rng.integers(1, len(frags)))]:
            inbox.receive(step, f)
        pending = inbox.fragments._pending
        assert len(pending) <= max_messages
        assert all(step - e["first"] <= timeout for e in pending.values())
