"""Shared test helpers."""
import os
from pathlib import Path

import pytest

# one thread each for torch/BLAS: tests run on a 2-core machine beside other work
os.environ.setdefault("OMP_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
# metrics.json keys that say when, where and how fast a run ran, not what it computed
CLOCK_KEYS = ("wall_s", "profile", "provenance")


def what_it_computed(metrics: dict) -> dict:
    """A run's metrics without CLOCK_KEYS: equal for two runs of one seed and config."""
    return {k: v for k, v in metrics.items() if k not in CLOCK_KEYS}
SHARED = REPO.parent / "shared"


@pytest.fixture
def small_cfg():
    from testbed import config

    def make(**over):
        sets = [f"{k}={v}" for k, v in over.items()]
        return config.load("small", overrides=["perception.mode=ideal", "run.max_steps=150", *sets])

    return make
