"""Shared test helpers."""
import os
from pathlib import Path

import pytest

# one thread each for torch/BLAS: tests run on a 2-core machine beside other work
os.environ.setdefault("OMP_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


@pytest.fixture
def small_cfg():
    from testbed import config

    def make(**over):
        sets = [f"{k}={v}" for k, v in over.items()]
        return config.load("small", overrides=["perception.mode=ideal", "run.max_steps=150", *sets])

    return make
