"""Path following: pure pursuit on the waypoint list, with turn-in-place for large heading
errors and a slow-down near the goal. Works on whichever pose the robot believes."""
from __future__ import annotations

import math

import numpy as np

from testbed.geometry import wrap_angle

MAX_LATERAL_ACCEL = 1.5   # m/s^2


def pure_pursuit(pose, path: np.ndarray, lookahead: float, max_v: float, max_w: float,
                 goal_tol: float) -> tuple[float, float, bool]:
    """(v, w, reached) towards the path point about `lookahead` ahead of the robot."""
    x, y, th = pose
    d = np.hypot(path[:, 0] - x, path[:, 1] - y)
    last = np.hypot(path[-1, 0] - x, path[-1, 1] - y)
    if last < goal_tol:
        return 0.0, 0.0, True
    i = int(np.argmin(d))
    ahead = np.flatnonzero(d[i:] >= lookahead)
    tx, ty = path[i + ahead[0]] if len(ahead) else path[-1]
    alpha = wrap_angle(math.atan2(ty - y, tx - x) - th)
    if abs(alpha) > 0.9:
        return 0.0, math.copysign(max_w * 0.8, alpha), False
    v = max_v * max(math.cos(alpha), 0.0) * min(1.0, last / 0.8 + 0.2)
    L = max(math.hypot(tx - x, ty - y), 1e-3)
    w = float(np.clip(2.0 * v * math.sin(alpha) / L + 1.2 * alpha, -max_w, max_w))
    # slow down in curves: the lateral acceleration v * w makes the wheels slip sideways
    v = min(v, MAX_LATERAL_ACCEL / max(abs(w), 1e-6))
    return v, w, False
