"""RGB sensor noise: a per-frame exposure gain (log-normal) and additive Gaussian noise."""
from __future__ import annotations

import numpy as np

from testbed.sensors.settings import RgbNoiseConfig


class RgbNoise:
    def __init__(self, cfg: RgbNoiseConfig, scale: float, rng: np.random.Generator):
        self.cfg, self.scale, self.rng = cfg, float(scale), rng

    def apply(self, rgb: np.ndarray) -> np.ndarray:
        """Noisy copy of an HxWx3 uint8 image; scale 0 returns an exact copy."""
        rgb = np.asarray(rgb)
        if self.scale <= 0:
            return rgb.copy()
        gain = np.exp(self.rng.normal(0.0, self.cfg.exposure_sigma * self.scale))
        img = rgb.astype(np.float32) * np.float32(gain / 255.0)
        if self.cfg.sigma > 0:
            img += self.rng.normal(0.0, self.cfg.sigma * self.scale, img.shape).astype(np.float32)
        return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)
