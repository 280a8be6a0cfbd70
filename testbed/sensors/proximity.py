"""A ring of short-range distance sensors around the base (a safety scanner or sonar ring),
read at the control rate with one PyBullet ray batch for the whole team. The camera runs at
a few hertz: too slow alone to stop a robot at 1 m/s before it touches a teammate."""
from __future__ import annotations

import numpy as np
import pybullet as p

N_RAYS = 16
HEIGHT_M = 0.15     # through the robots' bodies and the shelves' bases
RANGE_M = 1.5
ANGLES = np.linspace(-np.pi, np.pi, N_RAYS, endpoint=False)   # ray bearings in the robot frame


class ProximityRing:
    def __init__(self, client: int, ignore_ids, rng: np.random.Generator, noise_std: float, start_m: float):
        self.client = client
        self.start_m = start_m   # rays start at the footprint radius, outside the body
        self.ignore = set(int(i) for i in ignore_ids)   # targets: meant to be approached
        self.rng = rng
        self.noise_std = noise_std

    def read(self, poses: list[tuple[float, float, float]], bodies: list[int]) -> np.ndarray:
        """Free distance (from the footprint) along each ray, robots x rays, inf beyond range.
        A ray that starts inside its own robot's body (a corner) sees nothing."""
        if not poses:
            return np.zeros((0, N_RAYS))
        a = np.array([th for _, _, th in poses])[:, None] + ANGLES[None, :]
        xy = np.array([(x, y) for x, y, _ in poses])[:, None, :]
        d = np.stack([np.cos(a), np.sin(a)], axis=-1)
        start = xy + self.start_m * d
        end = xy + (self.start_m + RANGE_M) * d
        z = np.full(start.shape[:2] + (1,), HEIGHT_M)
        res = p.rayTestBatch(np.concatenate([start, z], -1).reshape(-1, 3).tolist(),
                             np.concatenate([end, z], -1).reshape(-1, 3).tolist(), physicsClientId=self.client)
        out = np.full(len(res), np.inf)
        own = np.repeat(bodies, N_RAYS)
        for k, (body, _link, frac, *_rest) in enumerate(res):
            if body >= 0 and body not in self.ignore and body != own[k]:
                out[k] = frac * RANGE_M
        out = out.reshape(len(poses), N_RAYS)
        if self.noise_std > 0:
            finite = np.isfinite(out)
            out[finite] = np.maximum(out[finite] + self.rng.normal(0, self.noise_std, finite.sum()), 0.0)
        return out
