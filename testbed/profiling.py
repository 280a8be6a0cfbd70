"""Stage timers for `testbed run --profile` and `testbed bench`. When off, `stage()` hands
back one shared no-op context, so the instrumentation costs a function call.

Memory stays bounded over long runs: per stage, the call count and the total time are exact,
and the timings kept for the median are the first KEEP of them, then a uniform reservoir
sample of KEEP (Algorithm R, seeded per stage name, so runs repeat): the median is exact up
to KEEP calls and an estimate beyond."""
from __future__ import annotations

import contextlib
import random
import time
import zlib

import numpy as np

STAGES = ("physics", "render", "noise", "icp", "ekf", "detection", "mapping", "edges", "anchors",
          "events_codec", "channel", "fusion", "planning")
KEEP = 4096   # timings kept per stage
_NOOP = contextlib.nullcontext()


class StageStats:
    """One stage's calls, total seconds and a bounded sample of its timings."""
    __slots__ = ("calls", "total_s", "kept", "_rng", "_keep")

    def __init__(self, name: str, keep: int = KEEP):
        self.calls, self.total_s, self.kept, self._keep = 0, 0.0, [], keep
        self._rng = random.Random(zlib.crc32(name.encode()))

    def add(self, seconds: float) -> None:
        self.calls += 1
        self.total_s += seconds
        if len(self.kept) < self._keep:
            self.kept.append(seconds)
        else:
            j = self._rng.randrange(self.calls)
            if j < self._keep:
                self.kept[j] = seconds


class Profiler:
    def __init__(self, enabled: bool = False, keep: int = KEEP):
        self.enabled = enabled
        self.keep = keep
        self.stages: dict[str, StageStats] = {}

    def _stats(self, name: str) -> StageStats:
        st = self.stages.get(name)
        if st is None:
            st = self.stages[name] = StageStats(name, self.keep)
        return st

    def stage(self, name: str):
        return _Timer(self._stats(name)) if self.enabled else _NOOP

    def add(self, name: str, seconds: float) -> None:
        if self.enabled:
            self._stats(name).add(seconds)

    def summary(self) -> dict:
        """Per stage: calls, median and total milliseconds, and share of the total."""
        total = sum(st.total_s for st in self.stages.values()) or 1.0
        out = {}
        for name in sorted(self.stages, key=lambda n: STAGES.index(n) if n in STAGES else 99):
            st = self.stages[name]
            out[name] = {"calls": st.calls, "median_ms": float(np.median(st.kept) * 1e3),
                         "total_s": float(st.total_s), "share": float(st.total_s / total)}
        return out


class _Timer:
    __slots__ = ("stats", "t0")

    def __init__(self, stats: StageStats):
        self.stats = stats

    def __enter__(self):
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.stats.add(time.perf_counter() - self.t0)
        return False
