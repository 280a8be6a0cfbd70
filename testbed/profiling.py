"""Stage timers for `testbed run --profile` and `testbed bench`. When off, `stage()` hands
back one shared no-op context, so the instrumentation costs a function call."""
from __future__ import annotations

import contextlib
import time
from collections import defaultdict

import numpy as np

STAGES = ("physics", "render", "noise", "icp", "ekf", "detection", "mapping", "edges", "anchors",
          "events_codec", "channel", "fusion", "planning")
_NOOP = contextlib.nullcontext()


class Profiler:
    def __init__(self, enabled: bool = False):
        self.enabled = enabled
        self.samples: dict[str, list[float]] = defaultdict(list)

    def stage(self, name: str):
        return _Timer(self.samples[name]) if self.enabled else _NOOP

    def add(self, name: str, seconds: float) -> None:
        if self.enabled:
            self.samples[name].append(seconds)

    def summary(self) -> dict:
        """Per stage: calls, median and total milliseconds, and share of the total."""
        total = sum(sum(v) for v in self.samples.values()) or 1.0
        out = {}
        for name in sorted(self.samples, key=lambda n: STAGES.index(n) if n in STAGES else 99):
            v = np.asarray(self.samples[name])
            out[name] = {"calls": int(v.size), "median_ms": float(np.median(v) * 1e3),
                         "total_s": float(v.sum()), "share": float(v.sum() / total)}
        return out


class _Timer:
    __slots__ = ("bucket", "t0")

    def __init__(self, bucket: list):
        self.bucket = bucket

    def __enter__(self):
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.bucket.append(time.perf_counter() - self.t0)
        return False
