"""Voxel hashing of 3D points, shared by the anchor maps and the position fix's reference map."""
from __future__ import annotations

import numpy as np


def voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    """One int64 per voxel index triple (21 bits per axis, two's complement wrapped)."""
    ijk = np.floor(points / voxel).astype(np.int64) & 0x1FFFFF
    return (ijk[:, 0] << 42) | (ijk[:, 1] << 21) | ijk[:, 2]
