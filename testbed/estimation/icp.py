"""KISS-ICP front end on robot-frame depth clouds, and the Localizer that fuses it with wheel
odometry in the pose EKF.

KISS-ICP is LiDAR odometry; on a depth camera it needs help:
- each cloud is levelled on its floor plane (the base pitches a degree or two on its casters,
  so the far floor would climb over any fixed height cut and walls would lean), then the
  floor is cut away (it hides the lack of horizontal structure);
- the odometry increment is the motion prior, and the pose is projected to SE2;
- frames whose horizontal geometry cannot constrain both directions (a corridor of two
  parallel walls) are degenerate: ICP keeps the prior's position along the weak direction
  and the frame is not used as a measurement;
- a result many sigmas from the odometry increment is refused and the frame follows the
  prior;
- the local map is updated at the pose settled on after these checks, never at a raw
  registration that was then corrected or refused (KISS-ICP's register_frame() is spelled
  out in IcpFrontEnd.register for that);
- the same horizontal normals give each frame's Manhattan direction, from which the Localizer
  takes an absolute heading measurement modulo 90 degrees (estimation/manhattan.py).

The filter's ICP measurement is the increment between frames (`icp_update: relative`, the
default, by stochastic cloning): with the heading held by the Manhattan measurement, the
increments are both more accurate and honest than the absolute ICP pose. That pose is measured
against KISS-ICP's local map, which drifts with the robot, so fusing it as independent makes
the filter's covariance shrink to ICP's 5 cm while it is metres off. `icp_update: absolute`
stays for comparison; it moves the ICP frame onto the filter after icp_reanchor_after gated
frames in a row (once ICP has slipped, the gate would otherwise reject it for good). Above nominal noise an increment's std grows with noise.scale
(EstimationConfig.for_noise).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from testbed.estimation.ekf import PoseEKF
from testbed.estimation.manhattan import ManhattanHeading, wall_manhattan
from testbed.estimation.settings import EstimationConfig
from testbed.geometry import compose, relative_pose, se2_matrix, wrap_angle
from testbed.sensors.floor_plane import level_on_floor


def as_matrix(delta) -> np.ndarray:
    """A 4x4 transform from an SE2 triple (x, y, theta) or a 4x4."""
    d = np.asarray(delta, float)
    return d.copy() if d.shape == (4, 4) else se2_matrix(*d)


def to_se2(T: np.ndarray) -> np.ndarray:
    """Planar part (x, y, yaw) of a 4x4 transform."""
    return np.array([T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])])


def _rot2(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def first_in_each_cell(keys: np.ndarray) -> np.ndarray:
    """Index of the first row of each distinct (i, j) cell key, cells in lexicographic order:
    np.unique(keys, axis=0, return_index=True)[1], with the two columns packed into one int64
    key (np.unique along an axis sorts rows as records, about 10x slower)."""
    if not len(keys):
        return np.zeros(0, np.int64)
    i, j = keys[:, 0] - keys[:, 0].min(), keys[:, 1] - keys[:, 1].min()
    return np.unique(i * (j.max() + 1) + j, return_index=True)[1]


def surface_normals(points_xy: np.ndarray, voxel: float, k: int):
    """Horizontal surface normals of a cloud (one per occupied voxel) and how line-like each
    neighbourhood is (0: a blob, 1: a straight wall). None if too few points."""
    p = points_xy[first_in_each_cell(np.floor(points_xy / voxel).astype(np.int64))]
    if len(p) <= k:
        return None
    _, nb = cKDTree(p).query(p, k=k)
    q = p[nb] - p[nb].mean(axis=1, keepdims=True)          # (n, k, 2)
    C = np.einsum("nki,nkj->nij", q, q) / k
    w, V = np.linalg.eigh(C)                                # ascending eigenvalues
    return V[:, :, 0], 1.0 - w[:, 0] / np.maximum(w[:, 1], 1e-12)


def normal_scatter(points_xy: np.ndarray, voxel: float, k: int) -> np.ndarray | None:
    """2x2 scatter of the horizontal surface normals, weighted by how line-like each
    neighbourhood is. Its eigenvalues are the point-to-plane information on x and y: a small
    one means translation along that direction is unobservable. None if too few points."""
    found = surface_normals(points_xy, voxel, k)
    return None if found is None else _scatter(*found)


def _scatter(normals, linearity) -> np.ndarray:
    M = np.einsum("n,ni,nj->ij", linearity, normals, normals)
    return M / max(linearity.sum(), 1e-12)


@dataclass
class IcpResult:
    ok: bool
    reason: str = ""
    pose: np.ndarray | None = None       # (x, y, theta) in the ICP frame (robot start pose)
    delta: np.ndarray | None = None      # (x, y, theta) since the last frame, previous robot frame
    cov: np.ndarray | None = None        # 3x3 of pose (icp_sigma_*), shaped by the geometry
    cov_delta: np.ndarray | None = None  # 3x3 of delta (icp_rel_sigma_*), same shaping
    n_points: int = 0
    ratio: float = float("nan")          # min/max eigenvalue of the normal scatter
    manhattan: tuple[float, float, int] | None = None  # (phi, strength, pieces), robot frame


class IcpFrontEnd:
    def __init__(self, cfg: EstimationConfig, threads: int = 1):
        from kiss_icp.config import KISSConfig  # heavy import kept out of module import
        from kiss_icp.config.config import (AdaptiveThresholdConfig, DataConfig, MappingConfig,
                                            RegistrationConfig)
        from kiss_icp.kiss_icp import KissICP
        self.cfg = cfg
        kcfg = KISSConfig(
            data=DataConfig(max_range=cfg.icp_max_range_m, min_range=cfg.icp_min_range_m,
                            deskew=False),
            mapping=MappingConfig(voxel_size=cfg.icp_voxel_m,
                                  max_points_per_voxel=cfg.icp_max_points_per_voxel),
            registration=RegistrationConfig(max_num_threads=threads,
                                            max_num_iterations=cfg.icp_max_iterations),
            adaptive_threshold=AdaptiveThresholdConfig(
                initial_threshold=cfg.icp_initial_threshold_m, min_motion_th=cfg.icp_min_motion_m))
        self.icp = KissICP(kcfg)
        self._no_stamps = np.empty(0)

    @property
    def pose(self) -> np.ndarray:
        """Current SE2 pose in the ICP frame (follows the prior when frames are skipped)."""
        return to_se2(self.icp.last_pose)

    def preprocess(self, points) -> np.ndarray:
        """Finite points within the range limits, levelled on the floor, between the floor
        cut (growing with range: far floor pixels are the noisiest) and the ceiling cut."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        p = p[np.all(np.isfinite(p), axis=1)]
        r = np.linalg.norm(p, axis=1)
        c = self.cfg
        inside = (r >= c.icp_min_range_m) & (r <= c.icp_max_range_m)
        p, r = p[inside], r[inside]
        if c.floor_level:
            p = level_on_floor(p)
        keep = ((p[:, 2] >= c.floor_cut_m + c.floor_cut_slope * r) & (p[:, 2] <= c.ceiling_cut_m))
        return np.ascontiguousarray(p[keep])

    def register(self, points_robot, odom_delta=None, prior_cov=None) -> IcpResult:
        """Register one robot-frame cloud. odom_delta: the odometry increment since the last
        call (SE2 triple or 4x4), used as the motion prior; None keeps KISS-ICP's
        constant-velocity prior. prior_cov: the 3x3 covariance of odom_delta; given, a result
        more than icp_odom_gate_k sigmas from the prior is refused (reason
        "disagrees_with_prior") and the frame is mapped at the prior's pose instead.

        KISS-ICP's register_frame() is spelled out here (voxelize, align to the local map,
        adapt the threshold, update the map) so that the map is updated at the pose this front
        end settles on (planar, the prior along a degenerate direction, the prior if the result
        is refused), never at a raw registration that was then corrected or thrown away."""
        cfg, icp = self.cfg, self.icp
        if odom_delta is not None:
            icp.last_delta = as_matrix(odom_delta)
        prev_T = icp.last_pose.copy()
        prev = to_se2(prev_T)
        guess_T = prev_T @ icp.last_delta
        guess = to_se2(guess_T)
        try:
            pts = self.preprocess(points_robot)
        except Exception as exc:  # malformed input: the frame is lost, tracking goes on
            return self._skip(prev_T, guess_T, f"bad_input: {exc}")
        n = len(pts)
        if n < cfg.min_points:
            return self._skip(prev_T, guess_T, "too_few_points", n)
        found = surface_normals(pts[:, :2], cfg.icp_voxel_m, cfg.normal_neighbours)
        if found is None:
            return self._skip(prev_T, guess_T, "too_few_points", n)
        # the same normals give the degeneracy test and the Manhattan heading (measured on a
        # mission: finer, 5 cm neighbourhoods were twice as noisy and used fewer frames)
        M, manhattan = _scatter(*found), wall_manhattan(*found)
        evals, evecs = np.linalg.eigh(M)
        ratio = float(evals[0] / max(evals[1], 1e-12))
        source, frame_down = icp.voxelize(pts)

        first = icp.local_map.empty()
        T = guess_T
        if not first:
            try:
                sigma = icp.adaptive_threshold.get_threshold()
                T = icp.registration.align_points_to_map(
                    points=source, voxel_map=icp.local_map, initial_guess=guess_T,
                    max_correspondance_distance=3 * sigma, kernel=sigma)
            except Exception as exc:  # never let the front end crash an episode
                return self._skip(prev_T, guess_T, f"icp_error: {exc}", n)
            if not np.all(np.isfinite(T)):
                return self._skip(prev_T, guess_T, "icp_error: non-finite pose", n)
        pose = to_se2(T)

        reason = "first_frame" if first else ""
        degenerate = ratio < cfg.degeneracy_ratio
        if degenerate and not first:
            # Along the weak direction ICP only slides; take the prior's position there.
            v = _rot2(pose[2]) @ evecs[:, 0]
            pose[:2] += v * (v @ (guess[:2] - pose[:2]))
            reason = "degenerate"
        delta = relative_pose(prev, pose)
        info_xy = M / evals[1]
        cov_delta = self._cov(info_xy, delta[2], cfg.icp_rel_sigma_xy, cfg.icp_rel_sigma_theta)
        if not reason and prior_cov is not None:
            e = delta - relative_pose(prev, guess)
            e[2] = wrap_angle(e[2])
            d2 = float(e @ np.linalg.solve(np.asarray(prior_cov) + cov_delta, e))
            if d2 > cfg.icp_odom_gate_k ** 2:
                pose, reason = guess.copy(), "disagrees_with_prior"
                delta = relative_pose(prev, pose)

        T = se2_matrix(*pose) if (cfg.icp_planar or reason) else T
        icp.adaptive_threshold.update_model_deviation(np.linalg.inv(guess_T) @ T)
        icp.local_map.update(frame_down, T)
        icp.last_delta = np.linalg.inv(prev_T) @ T
        icp.last_pose = T
        if reason:
            return IcpResult(False, reason, pose=pose, n_points=n, ratio=ratio, manhattan=manhattan)
        # Shape the covariance by the geometry: sigma^2 along the best-constrained horizontal
        # direction, up to sigma^2 / ratio along the weakest.
        return IcpResult(True, "", pose=pose, delta=delta,
                         cov=self._cov(info_xy, pose[2], cfg.icp_sigma_xy, cfg.icp_sigma_theta),
                         cov_delta=cov_delta, n_points=n, ratio=ratio, manhattan=manhattan)

    @staticmethod
    def _cov(info_xy, theta, sigma_xy, sigma_theta) -> np.ndarray:
        R = _rot2(theta)  # scatter is in the current robot frame; rotate it to the output's
        cov = np.zeros((3, 3))
        cov[:2, :2] = sigma_xy ** 2 * R @ np.linalg.inv(info_xy) @ R.T
        cov[2, 2] = sigma_theta ** 2
        return cov

    def _skip(self, prev_T, guess, reason, n=0) -> IcpResult:
        """Frame not registered: follow the motion prior so the next frame starts right."""
        self.icp.last_pose = guess
        self.icp.last_delta = np.linalg.inv(prev_T) @ guess
        return IcpResult(False, reason, pose=self.pose, n_points=n)


@dataclass
class LocalizerCounters:
    frames: int = 0
    accepted: int = 0
    rejected_gate: int = 0   # EKF chi2 gate or the ICP-vs-odometry check
    rejected_odom: int = 0   # of those, by the ICP-vs-odometry check
    degenerate: int = 0      # too few points or ill-conditioned geometry
    failed: int = 0          # kiss-icp errors, bad input
    heading_updates: int = 0  # Manhattan heading measurements taken
    reasons: dict = field(default_factory=dict)


class Localizer:
    """Wheel odometry increments + KISS-ICP in one PoseEKF.

    odom_tick() at the control rate, camera_frame() at the camera rate. pose_odom is the wheel
    odometry alone, pose_dead_reckoning the increments the filter predicts with (the wheels'
    distance and the gyro's heading when there is a gyro; else the same as pose_odom),
    pose_icp the ICP track anchored at the start estimate, pose_ekf the fusion."""

    def __init__(self, cfg: EstimationConfig, pose0=(0.0, 0.0, 0.0), cov0=None, threads: int = 1):
        self.cfg = cfg
        # The bias state is only observable through ICP; without it, it is dead weight.
        bias = cfg.heading_bias_std if cfg.icp_enabled else 0.0
        self.ekf = PoseEKF(pose0, cov0, cfg.gate_chi2, bias, cfg.heading_bias_walk)
        self.icp = IcpFrontEnd(cfg, threads) if cfg.icp_enabled else None
        self.manhattan = ManhattanHeading(cfg) if cfg.icp_enabled and cfg.manhattan_heading else None
        self.anchor = np.asarray(pose0, float).copy()  # ICP frame = the robot's start estimate
        self.icp_frame = self.anchor.copy()  # where absolute updates place the ICP frame
        self._gated_in_row = 0
        self.pose_odom = self.anchor.copy()
        self.pose_dead_reckoning = self.anchor.copy()
        self.pose_icp = self.anchor.copy()
        self.counters = LocalizerCounters()
        self.last_result: IcpResult | None = None
        self._reset_interval()

    @property
    def pose_ekf(self) -> np.ndarray:
        return self.ekf.pose

    @property
    def cov(self) -> np.ndarray:
        return self.ekf.cov

    def _reset_interval(self):
        self._odom_delta = np.zeros(3)    # odometry increment since the last camera frame
        self._odom_cov = np.zeros((3, 3))
        self.ekf.clone()

    def odom_tick(self, delta, Q, wheel_delta=None) -> None:
        """delta, Q: the increment the filter predicts with; wheel_delta: the wheels' own
        increment when delta takes its heading from elsewhere (the gyro)."""
        delta = np.asarray(delta, float)
        Q = np.asarray(Q, float) * self.cfg.odom_cov_inflation   # a new array: the caller's stays
        if self.cfg.heading_turn_std > 0:   # the turn's systematic part (EstimationConfig)
            Q[2, 2] += self.cfg.heading_turn_std ** 2 * abs(float(delta[2]))
        self.ekf.predict(delta, Q)
        self.pose_dead_reckoning = compose(self.pose_dead_reckoning, delta)
        self.pose_odom = compose(self.pose_odom, delta if wheel_delta is None else wheel_delta)
        # Accumulate the interval increment and its covariance (compounding Jacobians).
        d, th = self._odom_delta, self._odom_delta[2]
        c, s = math.cos(th), math.sin(th)
        J1 = np.array([[1, 0, -s * delta[0] - c * delta[1]],
                       [0, 1, c * delta[0] - s * delta[1]], [0, 0, 1]])
        J2 = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        self._odom_cov = J1 @ self._odom_cov @ J1.T + J2 @ Q @ J2.T
        self._odom_delta = compose(d, delta)

    def camera_frame(self, points_robot) -> IcpResult | None:
        if self.icp is None:
            return None
        cnt = self.counters
        cnt.frames += 1
        res = self.icp.register(points_robot, self._odom_delta, self._odom_cov)
        self.last_result = res
        self.pose_icp = compose(self.anchor, self.icp.pose)
        if not res.ok:
            key = res.reason.split(":")[0]
            cnt.reasons[key] = cnt.reasons.get(key, 0) + 1
            if key in ("too_few_points", "degenerate"):
                cnt.degenerate += 1
            elif key == "disagrees_with_prior":   # the ICP-vs-odometry check
                cnt.rejected_gate += 1
                cnt.rejected_odom += 1
            elif key != "first_frame":
                cnt.failed += 1
        elif self._ekf_update(res):
            cnt.accepted += 1
            self._gated_in_row = 0
        else:
            cnt.rejected_gate += 1
            self._gated_in_row += 1
            if self._gated_in_row >= self.cfg.icp_reanchor_after:
                # The ICP track has slipped away from the filter for good: move the ICP frame
                # so that the track continues from the filter's pose, and use it from there.
                self.icp_frame = compose(self.ekf.pose, relative_pose(res.pose, np.zeros(3)))
                self._gated_in_row = 0
        self._heading_update(res)
        self._reset_interval()
        return res

    def position_fix(self, z, R) -> float:
        """A position measurement from outside (a teammate's map, scene/relocalize.py), fused
        by covariance intersection; returns its weight omega on the filter."""
        return self.ekf.update_position_ci(z, R)

    def _heading_update(self, res: IcpResult) -> None:
        """Manhattan-world heading (estimation/manhattan.py): the dominant wall direction of a
        frame is an absolute heading measurement modulo 90 degrees. It stops the heading drift
        that ICP's local map cannot (the map drifts with the robot), which is what turns a few
        degrees of heading error into metres of position error over a mission."""
        if self.manhattan is None or not self.manhattan.update(self.ekf, res.manhattan):
            return
        self.counters.heading_updates += 1
        # Turn the ICP frame about the robot so that the ICP track takes the corrected heading
        # too; otherwise the next absolute ICP update pulls the heading back.
        icp_pose = self.icp.pose
        here = compose(self.icp_frame, icp_pose)
        here[2] = self.ekf.pose[2]
        self.icp_frame = compose(here, relative_pose(icp_pose, np.zeros(3)))

    def _ekf_update(self, res: IcpResult) -> bool:
        if self.cfg.icp_update == "relative":
            return self.ekf.update_relative(res.delta, res.cov_delta)
        z = compose(self.icp_frame, res.pose)
        R = np.eye(3)
        R[:2, :2] = _rot2(self.icp_frame[2])
        return self.ekf.update_pose(z, R @ res.cov @ R.T)
