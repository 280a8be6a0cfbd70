"""Trajectory error metrics. No alignment: every estimate starts at the known true start pose,
so any offset is error the robot really acts on."""
from __future__ import annotations

import numpy as np


def ate_rmse(true_xy, est_xy) -> float:
    """Absolute trajectory error: RMS of the position errors over matched samples [m]."""
    t, e = np.asarray(true_xy, float)[:, :2], np.asarray(est_xy, float)[:, :2]
    if t.shape != e.shape:
        raise ValueError(f"trajectories differ in shape: {t.shape} vs {e.shape}")
    if len(t) == 0:
        return float("nan")
    return float(np.sqrt(np.mean(np.sum((t - e) ** 2, axis=1))))


def path_length(xy) -> float:
    xy = np.asarray(xy, float)[:, :2]
    return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))) if len(xy) > 1 else 0.0


def drift_percent(true_xy, est_xy, distance: float | None = None) -> float:
    """Final position error as a percentage of the distance travelled (the true path length
    when distance is None); NaN when nothing was travelled."""
    t, e = np.asarray(true_xy, float)[:, :2], np.asarray(est_xy, float)[:, :2]
    if len(t) == 0:
        return float("nan")
    d = path_length(t) if distance is None else float(distance)
    if d <= 0:
        return float("nan")
    return float(100.0 * np.linalg.norm(t[-1] - e[-1]) / d)
