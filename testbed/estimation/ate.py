"""Trajectory error metrics. No alignment: every estimate starts at the known true start pose,
so any offset is error the robot really acts on."""
from __future__ import annotations

import numpy as np

from testbed.geometry import wrap_angle


def ate_rmse(true_xy, est_xy) -> float:
    """Absolute trajectory error: RMS of the position errors over matched samples [m]."""
    t, e = np.asarray(true_xy, float)[:, :2], np.asarray(est_xy, float)[:, :2]
    if t.shape != e.shape:
        raise ValueError(f"trajectories differ in shape: {t.shape} vs {e.shape}")
    if len(t) == 0:
        return float("nan")
    return float(np.sqrt(np.mean(np.sum((t - e) ** 2, axis=1))))


class RunningAte:
    """The ATE of several estimates of one trajectory, summed sample by sample: constant memory
    however long the run (holding the samples grew 80 B a control tick a robot)."""

    def __init__(self, names):
        self.names = tuple(names)
        self._sq = np.zeros(len(self.names))
        self.samples = 0

    def add(self, true_xy, *est_xy) -> None:
        """One sample: the true position and each estimate's, in the order of names."""
        d = np.asarray(est_xy, float)[:, :2] - np.asarray(true_xy, float)[:2]
        self._sq += np.einsum("ij,ij->i", d, d)
        self.samples += 1

    def rmse(self) -> dict:
        """Each estimate's ATE [m]; empty before the first sample."""
        if not self.samples:
            return {}
        return {k: float(np.sqrt(v / self.samples)) for k, v in zip(self.names, self._sq)}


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


CHI2_95 = {1: 3.841, 2: 5.991}   # 95 % points of chi-square with 1 and 2 degrees of freedom


def consistency(true_poses, est_poses, covs) -> dict:
    """Is the filter's covariance honest? Per sample, the normalised estimation error squared
    (NEES) of position (2 dof, x y against the covariance's 2x2 block) and of heading
    (1 dof); a consistent filter has mean NEES equal to the degrees of freedom and 95 % of
    samples inside the chi-square 95 % bound. Over-confident: far fewer inside."""
    t, e, P = np.asarray(true_poses, float), np.asarray(est_poses, float), np.asarray(covs, float)
    if len(t) == 0:
        return {}
    d = t[:, :2] - e[:, :2]
    nees_xy = np.einsum("ni,nij,nj->n", d, np.linalg.inv(P[:, :2, :2]), d)
    dth = wrap_angle(t[:, 2] - e[:, 2])
    nees_th = dth ** 2 / P[:, 2, 2]
    return {"nees_pos_median": float(np.median(nees_xy)),
            "inside_95_pos": float(np.mean(nees_xy <= CHI2_95[2])),
            "nees_heading_median": float(np.median(nees_th)),
            "inside_95_heading": float(np.mean(nees_th <= CHI2_95[1]))}
