"""Planar geometry shared by every layer: angle wrapping, poses (x, y, theta) and SE(2)
transforms as 3x3 matrices (4x4 where 3D points are moved by a planar pose)."""
from __future__ import annotations

import math

import numpy as np


def wrap_angle(a):
    """Angle(s) [rad] wrapped into [-pi, pi). A Python or NumPy scalar stays a scalar of its
    own type; anything else (arrays, sequences) comes back as a NumPy array."""
    if isinstance(a, (int, float)):
        return (a + math.pi) % (2 * math.pi) - math.pi
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# ---------------------------------------------------------------------- poses (x, y, theta)

def compose(pose, delta) -> np.ndarray:
    """pose (x, y, theta) followed by a robot-frame increment delta."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    return np.array([x + c * delta[0] - s * delta[1], y + s * delta[0] + c * delta[1],
                     float(wrap_angle(th + delta[2]))])


def relative_pose(base, pose) -> np.ndarray:
    """pose expressed in the frame of base, both (x, y, theta): the inverse of compose."""
    c, s = math.cos(base[2]), math.sin(base[2])
    dx, dy = pose[0] - base[0], pose[1] - base[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, float(wrap_angle(pose[2] - base[2]))])


# ---------------------------------------------------------------------- SE(2) matrices

def se2(x: float, y: float, yaw: float) -> np.ndarray:
    """3x3 homogeneous transform of a planar pose."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def se2_params(T: np.ndarray) -> np.ndarray:
    """(x, y, yaw) of a 3x3 transform."""
    return np.array([T[0, 2], T[1, 2], np.arctan2(T[1, 0], T[0, 0])])


def apply_se2(T: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Nx2 points moved by a 3x3 transform."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return xy @ T[:2, :2].T + T[:2, 2]


def se2_about(delta: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Rotation by delta[2] about c followed by the translation delta[:2]."""
    T = se2(0.0, 0.0, delta[2])
    T[:2, 2] = c - T[:2, :2] @ c + delta[:2]
    return T


def se2_matrix(x: float, y: float, theta: float) -> np.ndarray:
    """4x4 homogeneous transform of a planar pose, for moving 3D points."""
    c, s = math.cos(theta), math.sin(theta)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = (x, y)
    return T
