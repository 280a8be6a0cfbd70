"""Depth-camera noise: Kinect-style axial and lateral noise, disparity quantisation, dropout.

Order of the terms, as in a structured-light sensor: lateral jitter (the pattern is matched at
a slightly wrong pixel), axial noise on the depth found there, quantisation of the disparity,
then pixel loss (random and at depth discontinuities) and range clipping. Every term is
multiplied by `scale`; scale 0 leaves valid depths untouched apart from the clipping.

The lateral sigma is Nguyen's figure in pixels of the Kinect's own 640x480 image (focal about
585 px). A rendered image of lower resolution is that sensor's image downsampled, so the
jitter in *its* pixels is lateral_px * fx / 585: the same angle, not the same pixel count.
(Applied in low-resolution pixels as is, 0.8 px at 128x96 is a 10x larger angular error; on
surfaces seen at a grazing angle, such as the shelf faces along an aisle, each jittered pixel
then takes a neighbour's depth several centimetres off the surface.)
"""
from __future__ import annotations

import numpy as np

from testbed.sensors.camera_model import Intrinsics
from testbed.sensors.settings import DepthNoiseConfig

KINECT_FOCAL_PX = 585.0  # focal length of the 640x480 sensor the lateral sigma refers to

# The 8 neighbour offsets (drow, dcol) of a pixel, for the edge test.
_NEIGHBOURS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


def axial_sigma(cfg: DepthNoiseConfig, z: np.ndarray) -> np.ndarray:
    """Nguyen et al. 2012: sigma_z = a + b (z - c)^2 [m]."""
    return cfg.axial_a + cfg.axial_b * (z - cfg.axial_c) ** 2


def depth_jump(depth: np.ndarray) -> np.ndarray:
    """Largest absolute depth difference to any finite 8-neighbour (0 where none)."""
    pad = np.pad(depth, 1, constant_values=np.nan)
    h, w = depth.shape
    jump = np.zeros_like(depth)
    for dr, dc in _NEIGHBOURS:  # 8 whole-image shifts, not a loop over pixels
        nb = pad[1 + dr:1 + dr + h, 1 + dc:1 + dc + w]
        jump = np.fmax(jump, np.abs(nb - depth))  # fmax ignores the NaNs of invalid pixels
    return jump


class DepthNoise:
    def __init__(self, cfg: DepthNoiseConfig, K: Intrinsics, scale: float,
                 rng: np.random.Generator, min_range_m: float = 0.0,
                 max_range_m: float = np.inf):
        self.cfg, self.K, self.scale, self.rng = cfg, K, float(scale), rng
        self.min_range, self.max_range = float(min_range_m), float(max_range_m)
        self._rows, self._cols = np.indices((K.height, K.width))
        self.lateral_sigma_px = cfg.lateral_px * K.fx / KINECT_FOCAL_PX  # in this camera's pixels

    def apply(self, depth_m: np.ndarray) -> np.ndarray:
        """Noisy copy of a metric depth image (float32 HxW, NaN = invalid)."""
        cfg, s, rng = self.cfg, self.scale, self.rng
        z = np.asarray(depth_m, dtype=np.float64).copy()
        with np.errstate(invalid="ignore"):
            z[~np.isfinite(z) | (z <= 0)] = np.nan
        if z.shape != self._rows.shape:  # images of another size than K: rebuild the grid
            self._rows, self._cols = np.indices(z.shape)
        h, w = z.shape
        clean = z

        if s > 0 and self.lateral_sigma_px > 0:
            # Sample each pixel's depth at a jittered position (nearest pixel: keeps edges sharp).
            sig = self.lateral_sigma_px * s
            r = np.clip(np.rint(self._rows + rng.normal(0, sig, z.shape)), 0, h - 1).astype(int)
            c = np.clip(np.rint(self._cols + rng.normal(0, sig, z.shape)), 0, w - 1).astype(int)
            z = z[r, c]

        if s > 0:
            z = z + rng.normal(0.0, 1.0, z.shape) * axial_sigma(cfg, z) * s

        if s > 0 and cfg.disparity_quant > 0:
            q = cfg.disparity_quant * s
            with np.errstate(divide="ignore", invalid="ignore"):
                disp = np.rint(cfg.baseline_focal / z / q) * q
                z = np.where(disp > 0, cfg.baseline_focal / disp, np.nan)

        lost = np.zeros(z.shape, dtype=bool)
        if s > 0 and cfg.edge_dropout > 0:
            edge = depth_jump(clean) > cfg.edge_jump_m
            lost |= edge & (rng.random(z.shape) < min(1.0, cfg.edge_dropout * s))
        if s > 0 and cfg.dropout > 0:
            lost |= rng.random(z.shape) < min(1.0, cfg.dropout * s)

        with np.errstate(invalid="ignore"):
            lost |= ~np.isfinite(z) | (z < self.min_range) | (z > self.max_range)
        z[lost] = np.nan
        return z.astype(np.float32)
