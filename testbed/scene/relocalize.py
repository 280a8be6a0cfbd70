"""A robot's position fix from its teammates' anchors (cooperative localization).

Every robot's frame starts as the true one and drifts with its pose error. An anchor placed
by a robot whose position covariance was C at the time sits about N(0, C) from the true
surface, whoever placed it and whenever. So a teammate's anchors that were placed with a
much smaller covariance than mine is now are landmarks: registering what I see now against
them says where I am, to about their error. Aligning a teammate's reports to my frame
(shared_scene.FrameAligner) cannot remove my own drift; this can.

ReferenceAnchors keeps, per voxel, the best-placed teammate anchor (smallest placement
variance), bounded in number. Relocalizer.fix registers my current anchors against the
references placed with a variance under `relocalize_ref_ratio` of mine and under
`relocalize_ref_max_std_m` squared (shift only: the Manhattan heading already holds the
heading, and a turn fitted to a small overlap is what throws far-away points off). An
accepted registration (one that moves me further than `relocalize_far_shift_m` must reach
`relocalize_far_fitness`, 0.8: repeating shelves fit a view well at a wrong offset) is a
candidate; when the next one, from a view at most `relocalize_confirm_s` later, agrees with
it within `relocalize_agree_m`, their mean shift becomes a position measurement z = my
position + the shift, with covariance the references' placement variance plus
relocalize_sigma_m squared. Repeated fixes against the same
references share their error, and a teammate may have been fixed from me: the filter fuses z
by covariance intersection (estimation/ekf.py: PoseEKF.update_position_ci), which stays
consistent whatever those correlations are. A robot that has taken a fix (its headers carry
its sum of fixes) never places references again: one wrong fix cannot spread through the
team.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from testbed.scene.objects import worst_std
from testbed.scene.registration import ICP_GATE0_M, MIN_FITNESS, planar_icp
from testbed.scene.settings import SceneConfig
from testbed.scene.voxels import voxel_keys


@dataclass
class PositionFix:
    z: np.ndarray        # my position (x, y) as the references have it
    R: np.ndarray        # 2x2 covariance of z
    shift: np.ndarray    # z minus my position estimate


class ReferenceAnchors:
    """Per voxel, the anchor placed with the smallest position variance, then the most
    confident (so the choice does not depend on the order a message lists its anchors in); at
    most max_voxels (the worst placed are evicted first, ties by voxel key: deterministic)."""

    def __init__(self, voxel_m: float, max_voxels: int):
        self.voxel, self.max_voxels = float(voxel_m), int(max_voxels)
        self.keys = np.zeros(0, np.int64)
        self.points = np.zeros((0, 3))
        self.var = np.zeros(0)           # placement variance [m^2], worst direction
        self.conf = np.zeros(0)

    def __len__(self) -> int:
        return len(self.keys)

    def add(self, points: np.ndarray, var: float, conf=None) -> None:
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        conf = np.ones(len(points)) if conf is None else np.asarray(conf, dtype=np.float64).reshape(-1)
        ok = np.isfinite(points).all(axis=1)
        points, conf = points[ok], conf[ok]
        if len(points) == 0 or not np.isfinite(var):
            return
        keys = np.concatenate([self.keys, voxel_keys(points, self.voxel)])
        pts = np.concatenate([self.points, points])
        variances = np.concatenate([self.var, np.full(len(points), float(var))])
        confs = np.concatenate([self.conf, conf])
        order = np.lexsort((-confs, variances, keys))   # by key, the best placed, the most confident
        keys, pts, variances, confs = keys[order], pts[order], variances[order], confs[order]
        first = np.r_[True, keys[1:] != keys[:-1]]
        self.keys, self.points, self.var, self.conf = keys[first], pts[first], variances[first], confs[first]
        if len(self.keys) > self.max_voxels:
            keep = np.sort(np.lexsort((self.keys, self.var))[: self.max_voxels])
            self.keys, self.points, self.var, self.conf = (self.keys[keep], self.points[keep],
                                                           self.var[keep], self.conf[keep])

    def better_than(self, var: float) -> tuple[np.ndarray, np.ndarray]:
        """References placed with a variance of at most var: points and variances."""
        ok = self.var <= var
        return self.points[ok], self.var[ok]


class Relocalizer:
    def __init__(self, cfg: SceneConfig):
        self.cfg = cfg
        self.refs = ReferenceAnchors(cfg.voxel_m, cfg.max_anchors)
        self.last_t = -np.inf
        self.accepted = 0
        self._candidate: tuple[float, np.ndarray] | None = None   # (time, shift) to confirm

    def add_reference(self, points: np.ndarray, cov, conf=None, fixed: bool = False) -> None:
        """A teammate's anchors as it sent them (its frame) and its position covariance
        then (its header: at or after their placement, so no smaller than theirs). Anchors
        placed worse than any fix may use (relocalize_ref_max_std_m) are not kept, nor those
        of a robot that has taken a fix (fixed: its header's sum of fixes is not zero), so one
        wrong fix cannot spread through the team."""
        var = worst_std(np.asarray(cov, float)[:2, :2]) ** 2
        if var <= self.cfg.relocalize_ref_max_std_m ** 2 and not fixed:
            self.refs.add(points, var, conf)

    def add_own(self, points: np.ndarray, my_cov, fixed: bool = False) -> None:
        """My own anchors of this frame: references too with relocalize_own (loop closure on
        what I mapped while I was surer of my position)."""
        if self.cfg.relocalize_own:
            self.add_reference(points, my_cov, fixed=fixed)

    def due(self, t: float, my_cov) -> bool:
        """Time for another try: the period has passed and I am uncertain enough to gain."""
        c = self.cfg
        return (t - self.last_t >= c.relocalize_period_s
                and worst_std(np.asarray(my_cov, float)[:2, :2]) >= c.relocalize_min_std_m)

    def fix(self, t: float, my_points: np.ndarray, my_xy, my_cov) -> PositionFix | None:
        """Register my current anchors (my frame) against the references placed much better
        than I am placed now; a position measurement, or None."""
        c = self.cfg
        self.last_t = t
        P = np.asarray(my_points, dtype=np.float64).reshape(-1, 3)
        my_cov = np.asarray(my_cov, float)[:2, :2]
        Q, qvar = self.refs.better_than(min(c.relocalize_ref_ratio * worst_std(my_cov) ** 2,
                                            c.relocalize_ref_max_std_m ** 2))
        need = c.align_min_overlap
        if len(P) < need or len(Q) < need:
            return None
        lo, hi = P.min(axis=0) - ICP_GATE0_M, P.max(axis=0) + ICP_GATE0_M
        near = ((Q >= lo) & (Q <= hi)).all(axis=1)
        Q, qvar = Q[near], qvar[near]
        if len(Q) < need:
            return None
        reg = planar_icp(P, Q, solve_yaw=False)
        if (reg is None or reg.matched < need or reg.fitness < MIN_FITNESS
                or reg.rmse > c.align_max_rmse_m or reg.constraint < c.align_min_constraint):
            return None
        shift = reg.T[:2, 2].copy()
        if np.hypot(*shift) > c.relocalize_far_shift_m and reg.fitness < c.relocalize_far_fitness:
            return None
        _, idx = cKDTree(Q).query(P + np.r_[shift, 0.0])
        R = (float(np.mean(qvar[idx])) + c.relocalize_sigma_m ** 2) * np.eye(2)
        if float(shift @ np.linalg.solve(my_cov + R, shift)) > c.relocalize_gate_chi2:
            return None
        # Repeating structure (shelf rows, pillars) can fit one view at a wrong offset; a
        # wrong offset rarely repeats from the next view, the true one does.
        cand, self._candidate = self._candidate, (t, shift)
        if (cand is None or t - cand[0] > c.relocalize_confirm_s
                or np.hypot(*(shift - cand[1])) > c.relocalize_agree_m):
            return None
        self._candidate = None
        shift = 0.5 * (shift + cand[1])
        self.accepted += 1
        return PositionFix(np.asarray(my_xy, float)[:2] + shift, R, shift)
