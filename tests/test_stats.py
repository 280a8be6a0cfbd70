"""The report's statistic: median with a seeded percentile bootstrap from five runs on, min-max
below, clipped to the metric's range."""
import numpy as np
import pytest

from testbed.report import stats


def test_few_runs_give_min_max():
    s = stats.summarize([3.0, 1.0, 2.0])
    assert (s.median, s.lo, s.hi, s.n, s.method) == (2.0, 1.0, 3.0, 3, "min-max")
    assert stats.summarize([]) is None and stats.summarize([float("nan"), None]) is None


def test_bootstrap_from_five_runs_seeded_and_inside_the_data():
    xs = [4.0, 1.0, 9.0, 2.0, 7.0, 3.0, 8.0]
    a, b = stats.summarize(xs), stats.summarize(list(reversed(xs)))
    assert a.method == "bootstrap" and a.n == 7 and a.median == 4.0
    assert (a.lo, a.hi) == (b.lo, b.hi)                  # seeded: the same interval every time
    assert min(xs) <= a.lo <= a.median <= a.hi <= max(xs)  # a percentile interval of a median
    assert a.hi - a.lo < max(xs) - min(xs)                  # narrower than the range
    same = stats.summarize([5.0] * 6)
    assert (same.lo, same.hi) == (5.0, 5.0)


@pytest.mark.parametrize("bounds", [(0.0, None), (0.0, 1.0)])
def test_intervals_clipped_to_the_metrics_range(bounds):
    rng = np.random.default_rng(1)
    for n in (2, 3, 6, 20):
        s = stats.summarize(list(rng.normal(0.05, 0.5, n)), bounds)
        assert 0.0 <= s.lo <= s.median <= s.hi
        if bounds[1] is not None:
            assert s.hi <= 1.0


def test_table_cell_text():
    assert stats.text(stats.summarize([0.4, 0.5])) == "0.45 [0.4–0.5]"
    assert stats.text(stats.summarize([1200.0, 1500.0])) == "1350 [1200–1500]"
    assert stats.text(None) == "—"
