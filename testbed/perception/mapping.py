"""Depth image -> 2D rays for the occupancy grid, in whatever frame the pose is given
(the robot's estimate in realistic mode). One ray per image column: free up to the nearest
obstacle, or up to the farthest floor seen when the column holds no obstacle.

Free space is marked only out to `free_range` (the range at which a target on that floor
would be detected): floor seen farther away, down a long aisle, is not searched, and marking it
free would take its frontier away while a target there is still unseen.

Heights are measured from the floor plane seen in the image (`floor_tilt`), not from a level
camera: the base rests on one caster and pitches 1-2 degrees, and with a level model the floor
rises 0.03 m per metre of range, so a stationary robot saw a wall of floor 4-5 m ahead of it.
(One did, facing the depot with its load, and never found a path there again.)"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from testbed.sensors.camera_model import Intrinsics, pixel_grid

FLOOR_Z = 0.06        # points below this height are floor ...
FLOOR_SLOPE = 0.015   # ... plus this much per metre of range (depth noise, what the tilt fit misses)
OBSTACLE_TOP_Z = 1.8  # points above this height cannot block the robot
TILT_FIT_RANGE_M = 4.0   # floor plane: fitted to low points this close ...
TILT_FIT_BAND_M = 0.03   # ... within this of the plane (two trimming rounds)
TILT_MAX = 0.06          # a fit steeper than this (3.4 degrees) is not the floor: keep level
TILT_MIN_POINTS = 40


def floor_tilt(forward: np.ndarray, lateral: np.ndarray, z: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """The floor plane z = gx forward + gy lateral + c under a level-camera model, fitted by
    trimmed least squares to near, low points; zeros when there is too little floor to tell."""
    cand = valid & (z < FLOOR_Z + 0.1) & (forward < TILT_FIT_RANGE_M)
    coef = np.zeros(3)
    for _ in range(3):
        if cand.sum() < TILT_MIN_POINTS:
            return np.zeros(3)
        A = np.column_stack([forward[cand], lateral[cand], np.ones(int(cand.sum()))])
        coef, *_ = np.linalg.lstsq(A, z[cand], rcond=None)
        resid = z - (coef[0] * forward + coef[1] * lateral + coef[2])
        cand &= np.abs(resid) < TILT_FIT_BAND_M
    if np.hypot(coef[0], coef[1]) > TILT_MAX or abs(coef[2]) > 0.1:
        return np.zeros(3)
    return coef


@dataclass
class Rays:
    origin: np.ndarray    # (2,) camera position in the map frame
    ends: np.ndarray      # (R, 2)
    hit: np.ndarray       # (R,) bool: the ray ended on an obstacle


class ColumnRays:
    """Precomputes per-column geometry for one camera."""

    def __init__(self, K: Intrinsics, cam_x: float, cam_z: float, max_range: float, col_stride: int = 2,
                 self_radius: float = 0.0, free_range: float | None = None):
        self.K = K
        self.cam_x, self.cam_z = cam_x, cam_z
        self.max_range = max_range
        self.free_range = max_range if free_range is None else min(free_range, max_range)
        self.self_radius = self_radius  # points this close to the base centre are the robot itself
        self.cols = np.arange(0, K.width, col_stride)
        xn, yn = pixel_grid(K)
        self.xn = xn[:, self.cols]
        self.yn = yn[:, self.cols]
        self.angle = np.arctan2(-self.xn[0], 1.0)  # column bearing in the robot frame

    def rays(self, depth: np.ndarray, pose: tuple[float, float, float]) -> Rays:
        horiz, obstacle, floor = self._classify(depth)
        r_obs = np.where(obstacle, horiz, np.inf).min(axis=0)
        r_floor = np.where(floor, horiz, 0.0).max(axis=0)
        hit = r_obs <= self.free_range
        r = np.where(hit, r_obs, np.minimum(np.maximum(r_floor, np.where(np.isfinite(r_obs), r_obs, 0.0)),
                                            self.free_range))
        keep = r > 0.05
        x, y, th = pose
        cx, cy = x + self.cam_x * np.cos(th), y + self.cam_x * np.sin(th)
        a = th + self.angle[keep]
        ends = np.stack([cx + r[keep] * np.cos(a), cy + r[keep] * np.sin(a)], axis=1)
        return Rays(origin=np.array([cx, cy]), ends=ends, hit=hit[keep])

    def obstacle_range(self, depth: np.ndarray) -> np.ndarray:
        """Per column (bearings `angle`), the horizontal range of the nearest obstacle point
        from the camera, inf where the column sees none: what hides the floor behind it."""
        horiz, obstacle, _ = self._classify(depth)
        return np.where(obstacle, horiz, np.inf).min(axis=0)

    def _classify(self, depth: np.ndarray):
        """Horizontal range of each sampled pixel and whether it is an obstacle or floor."""
        d = depth[:, self.cols]
        valid = np.isfinite(d) & (d > 0)
        dv = np.where(valid, d, 0.0)
        z_level = self.cam_z - self.yn * dv                   # height of each pixel's point, level camera
        gx, gy, c = floor_tilt(dv, -self.xn * dv, z_level, valid)
        z_robot = z_level - (gx * dv - gy * self.xn * dv + c)   # height above the floor seen
        horiz = np.where(valid, d * np.sqrt(1.0 + self.xn ** 2), np.nan)  # horizontal range
        if self.self_radius > 0:
            valid &= np.hypot(self.cam_x + d, self.xn * d) > self.self_radius
        floor_top = FLOOR_Z + FLOOR_SLOPE * np.nan_to_num(horiz)
        obstacle = valid & (z_robot > floor_top) & (z_robot < OBSTACLE_TOP_Z) & (horiz <= self.max_range)
        floor = valid & (z_robot <= floor_top) & (horiz <= self.max_range)
        return horiz, obstacle, floor

    def front_clearance(self, depth: np.ndarray, half_width: float) -> float:
        """Distance to the nearest obstacle point in the corridor straight ahead."""
        d = depth[:, self.cols]
        valid = np.isfinite(d) & (d > 0)
        z_robot = self.cam_z - self.yn * np.where(valid, d, 0.0)
        lateral = np.abs(self.xn * np.where(valid, d, 0.0))
        ahead = valid & (z_robot > FLOOR_Z) & (z_robot < OBSTACLE_TOP_Z) & (lateral < half_width)
        if not ahead.any():
            return np.inf
        return float(d[ahead].min() + self.cam_x)
