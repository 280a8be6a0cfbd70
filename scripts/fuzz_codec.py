"""The wire's long fuzz: random byte strings, mutations of valid packets and forgeries against a
receiver with the default configuration (tests/test_wire_fuzz.py is the short version).

Passes when: no exception other than CodecError, no decode taking more than --hang-s of CPU, every forgery
refused (and counted) while the genuine traffic around it gets through, and no single decode's
peak traced memory (tracemalloc, which numpy reports to) at or over 64 MiB.

    nice python scripts/fuzz_codec.py [--n 100000] [--seed 0]
Exit code 0 when it passes, 1 when it does not, 2 on bad arguments."""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import tracemalloc
import zlib
from collections import Counter

import numpy as np

from testbed.comms.codec import CodecError, _tag, decode, encode, split_packet
from testbed.comms.forgery import FORGERY_KINDS, Forger, big_update, sample_message
from testbed.comms.inbox import Inbox
from testbed.comms.settings import CommsConfig

MEMORY_LIMIT = 64 << 20
KEY = b"fuzz-team-key-0123456789abcdef"


class Stats:
    def __init__(self):
        self.outcomes: Counter = Counter()
        self.unexpected: list[str] = []
        self.slowest_s = 0.0        # CPU time of the slowest decode (wall time counts the machine's other work)
        self.slowest_wall_s = 0.0
        self.peak_bytes = 0

    def decode(self, data: bytes, key, hang_s: float) -> None:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        t0, c0 = time.perf_counter(), time.thread_time()
        try:
            decode(data, key)
            self.outcomes["valid"] += 1
        except CodecError as e:
            self.outcomes[e.reason] += 1
        except Exception as e:  # what the fuzz looks for
            self.unexpected.append(f"{type(e).__name__}: {e} on {data[:32].hex()}...")
        dt, wall = time.thread_time() - c0, time.perf_counter() - t0
        self.slowest_s = max(self.slowest_s, dt)
        self.slowest_wall_s = max(self.slowest_wall_s, wall)
        self.peak_bytes = max(self.peak_bytes, tracemalloc.get_traced_memory()[1] - base)
        if dt > hang_s:
            self.unexpected.append(f"decode took {dt:.2f} s of CPU on {data[:32].hex()}...")


def _crc_fixed(b: bytearray) -> bytes:
    if len(b) >= 4:
        b[-4:] = zlib.crc32(bytes(b[:-4])).to_bytes(4, "big")
    return bytes(b)


def random_strings(rng, n: int, stats: Stats, hang_s: float) -> None:
    for i in range(n):
        b = bytearray(rng.integers(0, 256, int(rng.integers(0, 400)), dtype=np.uint8).tobytes())
        if i % 2:
            b[:1] = b"\x03"                    # the current version: the parser goes further
        stats.decode(_crc_fixed(b) if i % 4 < 2 else bytes(b), None if i % 3 else KEY, hang_s)


def _retagged(b: bytearray) -> bytes:
    """The mutated bytes tagged under the team key, as an insider would: the parser behind the tag."""
    body = bytearray(b[:-4])
    if len(body) >= 3:
        body[2] = 8
    return _crc_fixed(bytearray(bytes(body) + _tag(KEY, bytes(body), 8) + bytes(4)))


def mutations(rng, n: int, stats: Stats, hang_s: float) -> None:
    """Half decoded without a key, half tagged after the mutation and decoded with it."""
    seeds = [encode(sample_message(rng, 1, i + 1)) for i in range(400)]
    seeds += split_packet(encode(big_update(rng, 2, 9)), 2, 5, 1200)
    for i in range(n):
        src = seeds[int(rng.integers(len(seeds)))]
        b = bytearray(src)
        op = int(rng.integers(6))
        if op == 0:                                 # flip bits
            for _ in range(int(rng.integers(1, 6))):
                p = int(rng.integers(8 * len(b)))
                b[p // 8] ^= 1 << (p % 8)
        elif op == 1:                               # truncate
            b = b[:int(rng.integers(len(b)))]
        elif op == 2:                               # a big value over a (length) field
            p = int(rng.integers(3, max(4, len(b) - 8)))
            b[p:p + 4] = [b"\xff\xff\xff\xff", b"\x00\x00\xff\xff", b"\x7f\xff\x00\x00", b"\x80\x00\x00\x00"][int(rng.integers(4))]
        elif op == 3:                               # change bytes
            for _ in range(int(rng.integers(1, 4))):
                b[int(rng.integers(len(b)))] = int(rng.integers(256))
        elif op == 4:                               # junk appended or inserted
            p = int(rng.integers(len(b) + 1))
            b[p:p] = rng.integers(0, 256, int(rng.integers(1, 32)), dtype=np.uint8).tobytes()
        else:                                       # a chunk deleted
            p = int(rng.integers(len(b)))
            del b[p:p + int(rng.integers(1, 16))]
        if i % 2:
            stats.decode(_retagged(b), KEY, hang_s)
        else:
            stats.decode(_crc_fixed(b) if rng.random() < 0.8 else bytes(b), None, hang_s)


def forgeries(rng, n: int, stats: Stats) -> Counter:
    """n forgeries, each between genuine packets; returns the forgeries accepted, by kind."""
    n_robots, me = 4, 0
    inbox = Inbox.from_config(CommsConfig(), me, n_robots, KEY)
    forger = Forger(rng, n_robots, me, KEY, compress=False)   # plain sections: the same checks, faster
    accepted: Counter = Counter()
    seq = [0] * n_robots
    big = big_update(rng, 3, 0)
    frags, msg_id = [], 0
    genuine_sent = genuine_got = 0
    for i in range(n):
        robot = 1 + i % (n_robots - 1)
        if not frags:                               # a fragmented message from robot 3, in flight
            seq[3] += 1
            msg_id += 1
            msg = dataclasses.replace(big, header=dataclasses.replace(big.header, seq=seq[3]))
            frags = split_packet(encode(msg, KEY, compress=False), 3, msg_id, 1200, KEY)
            genuine_sent += 1
        seq[robot] += 1
        packet = encode(sample_message(rng, robot, seq[robot]), KEY, compress=False)
        genuine_sent += 1
        genuine_got += inbox.receive(i, packet) is not None
        forger.heard.append(packet)
        forger.heard = forger.heard[-256:]
        kind = FORGERY_KINDS[i % len(FORGERY_KINDS)]
        before = sum(inbox.rejected.values())
        if inbox.receive(i, forger.forge(kind, frags)) is not None or sum(inbox.rejected.values()) != before + 1:
            accepted[kind] += 1
        f = frags.pop(0)
        forger.heard.append(f)
        genuine_got += inbox.receive(i, f) is not None
    stats.outcomes.update({f"rejected:{k}": v for k, v in inbox.rejected.items()})
    stats.outcomes["genuine sent"] += genuine_sent - (1 if frags else 0)   # the last message may be unfinished
    stats.outcomes["genuine accepted"] += genuine_got
    return accepted


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000, help="cases of each family")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hang-s", type=float, default=1.0, help="a decode taking more CPU seconds than this is a hang")
    args = ap.parse_args(argv)
    if args.n < 1 or not args.hang_s > 0:
        print("--n must be at least 1 and --hang-s positive", file=sys.stderr)
        return 2
    rng = np.random.default_rng(args.seed)
    tracemalloc.start()
    ok = True
    for name, run in (("random byte strings", random_strings), ("mutated valid packets", mutations)):
        stats, t0 = Stats(), time.perf_counter()
        run(rng, args.n, stats, args.hang_s)
        print(f"{name}: {args.n} in {time.perf_counter() - t0:.0f} s; unexpected {len(stats.unexpected)}; "
              f"slowest decode {1000 * stats.slowest_s:.1f} ms CPU ({1000 * stats.slowest_wall_s:.0f} ms wall); peak decode memory {stats.peak_bytes / 2**20:.2f} MiB")
        print("  outcomes: " + ", ".join(f"{k} {v}" for k, v in stats.outcomes.most_common()))
        for line in stats.unexpected[:10]:
            print("  " + line)
        ok &= not stats.unexpected and stats.peak_bytes < MEMORY_LIMIT
    stats, t0 = Stats(), time.perf_counter()
    accepted = forgeries(rng, args.n, stats)
    lost = stats.outcomes["genuine sent"] - stats.outcomes["genuine accepted"]
    print(f"forgeries: {args.n} ({', '.join(FORGERY_KINDS)}, in turn) in {time.perf_counter() - t0:.0f} s; "
          f"accepted {sum(accepted.values())} {dict(accepted)}; genuine messages lost {lost}")
    print("  " + ", ".join(f"{k} {v}" for k, v in sorted(stats.outcomes.items())))
    ok &= not accepted and lost == 0
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
