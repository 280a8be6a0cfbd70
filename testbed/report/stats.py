"""The one statistic every figure and table of the report shows: the median over seeds with an
interval, a 95 % percentile bootstrap of the median (scipy.stats.bootstrap, seeded) from
MIN_BOOTSTRAP runs on, the min-max range below that (a bootstrap of two or three values says
nothing), clipped to the metric's range (a distance is never below 0, a fraction stays in [0, 1])."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_BOOTSTRAP = 5          # fewer runs: min-max
CONFIDENCE = 0.95
RESAMPLES = 2000           # percentile bootstrap: a few thousand resamples settle the 2.5/97.5 % points
SEED = 0                   # the same rows give the same interval in every report
METHOD_TEXT = (f"median over seeds; interval: 95 % percentile bootstrap of the median ({RESAMPLES} "
               f"resamples) from n = {MIN_BOOTSTRAP} on, min-max below")


@dataclass(frozen=True)
class Summary:
    median: float
    lo: float
    hi: float
    n: int
    method: str            # "bootstrap" or "min-max"


def _seeded() -> dict:
    """The seeded generator, under the name this SciPy takes (rng from 1.15, random_state before)."""
    import inspect

    from scipy import stats

    name = "rng" if "rng" in inspect.signature(stats.bootstrap).parameters else "random_state"
    return {name: np.random.default_rng(SEED)}


def clip(v: float, bounds: tuple[float | None, float | None]) -> float:
    lo, hi = bounds
    if lo is not None:
        v = max(v, lo)
    if hi is not None:
        v = min(v, hi)
    return v


def summarize(values, bounds: tuple[float | None, float | None] = (None, None)) -> Summary | None:
    """Median and interval of the finite values; None without any."""
    from scipy import stats

    xs = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if not len(xs):
        return None
    med = float(np.median(xs))
    if len(xs) < MIN_BOOTSTRAP:
        lo, hi, method = float(xs.min()), float(xs.max()), "min-max"
    elif np.ptp(xs) == 0:   # every run the same: the bootstrap's distribution is one point
        lo, hi, method = med, med, "bootstrap"
    else:
        res = stats.bootstrap((xs,), np.median, confidence_level=CONFIDENCE, n_resamples=RESAMPLES,
                              method="percentile", vectorized=True, axis=-1, **_seeded())
        lo, hi, method = float(res.confidence_interval.low), float(res.confidence_interval.high), "bootstrap"
    return Summary(clip(med, bounds), clip(lo, bounds), clip(hi, bounds), len(xs), method)


def text(s: Summary | None) -> str:
    """'median [lo–hi]' for a table cell, 3 significant digits (whole numbers from 1000)."""
    if s is None:
        return "—"
    f = lambda v: f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"  # noqa: E731
    return f"{f(s.median)} [{f(s.lo)}–{f(s.hi)}]"
