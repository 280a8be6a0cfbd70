"""What a robot knows of each teammate, from the headers and heartbeats it hears."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Teammate:
    xy: tuple[float, float]
    stamp: float
    busy: bool = False
    goal: tuple[float, float] | None = None
    heard: float = 0.0      # receiver's time when last heard from
    cov: np.ndarray | None = None   # 2x2 position covariance in its latest header
    target: int = -1        # the entity its latest heartbeat names, -1 none
    carrying: bool = False  # ... and whether that entity rides on it
