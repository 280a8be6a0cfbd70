"""Pinhole camera conventions shared by rendering, noise, perception and estimation.

Frames: robot x forward, y left, z up. Camera optical frame (OpenCV): x right, y down,
z forward. Images are row-major HxW, pixel (u=column, v=row). Depth is metric z along the
optical axis, NaN where invalid.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Rotation taking optical-frame vectors into the robot frame.
R_ROBOT_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov(cls, width: int, height: int, fov_deg: float) -> "Intrinsics":
        """Vertical field of view, square pixels (as PyBullet's projection matrix).
        TinyRenderer samples each pixel at its corner, not its centre, so the image centre
        sits half a pixel off (W - 1)/2 and (H - 1)/2: cx = (W - 1)/2 + 0.5 (columns grow to
        the right) and cy = (H - 1)/2 - 0.5 (rows grow downwards, the image's y is flipped).
        Measured on noiseless renders: with these, wall points back-project onto the true
        surfaces at a median 0.0 mm and floor heights come out exact; cx = (W - 1)/2 put
        walls 13 mm off and turned every ICP increment by half a pixel (8.7 mrad at 128 x 96,
        80 deg), a sideways creep of 3-4 mm a frame (tests/test_anchors.py)."""
        fy = (height / 2) / math.tan(math.radians(fov_deg) / 2)
        return cls(width, height, fy, fy, (width - 1) / 2 + 0.5, (height - 1) / 2 - 0.5)

    @property
    def hfov(self) -> float:
        """Horizontal field of view [rad]."""
        return 2 * math.atan((self.width / 2) / self.fx)

    def scaled(self, width: int, height: int) -> "Intrinsics":
        sx, sy = width / self.width, height / self.height
        return Intrinsics(width, height, self.fx * sx, self.fy * sy,
                          (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5)


def pixel_grid(K: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Normalised ray coordinates ((u-cx)/fx, (v-cy)/fy) for every pixel."""
    u = (np.arange(K.width) - K.cx) / K.fx
    v = (np.arange(K.height) - K.cy) / K.fy
    return np.meshgrid(u, v)


def depth_to_points_optical(depth: np.ndarray, K: Intrinsics, stride: int = 1) -> np.ndarray:
    """Valid depth pixels as an Nx3 cloud in the optical frame."""
    d = depth[::stride, ::stride]
    xn, yn = pixel_grid(K)
    xn, yn = xn[::stride, ::stride], yn[::stride, ::stride]
    ok = np.isfinite(d) & (d > 0)
    z = d[ok]
    return np.stack([xn[ok] * z, yn[ok] * z, z], axis=1)


def T_robot_camera(cam_x: float, cam_z: float) -> np.ndarray:
    """4x4 pose of the optical frame in the robot frame (camera looking forward)."""
    T = np.eye(4)
    T[:3, :3] = R_ROBOT_OPTICAL
    T[:3, 3] = (cam_x, 0.0, cam_z)
    return T


def depth_to_points_robot(depth: np.ndarray, K: Intrinsics, T_robot_cam: np.ndarray,
                          stride: int = 1) -> np.ndarray:
    p = depth_to_points_optical(depth, K, stride)
    return p @ T_robot_cam[:3, :3].T + T_robot_cam[:3, 3]

