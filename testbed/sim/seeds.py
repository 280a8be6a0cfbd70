"""One episode's random streams, split from its seed: world layout, shared sensors, channel,
and one stream per robot, so that changing one consumer never shifts another's draws."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Seeds:
    world: np.random.Generator
    sensors: np.random.Generator
    channel: np.random.Generator
    robots: list[np.random.Generator]

    @classmethod
    def split(cls, seed: int, n: int) -> "Seeds":
        ss = np.random.SeedSequence(seed)
        w, s, c, r = ss.spawn(4)
        return cls(np.random.default_rng(w), np.random.default_rng(s), np.random.default_rng(c),
                   [np.random.default_rng(x) for x in r.spawn(n)])
