"""Geometric semantics: sparse 3D anchors from one depth frame.

Pipeline (all in the robot's *estimated* world frame):
1. back-project valid depth (optionally every `stride`-th pixel), drop points beyond
   max_range from the camera, level the cloud on the floor plane it shows
   (sensors/floor_plane.py), and drop points on the floor (z <= min_z) or above max_z
   (ceiling). Without the levelling, a base pitched by its load lifted far floor over the
   cut: rows of floor anchors, one per depth level, which registrations took for repeating
   walls (position fixes 0.4-0.5 m wrong at nominal noise);
2. Open3D voxel downsampling (one averaged point per occupied voxel);
3. Open3D statistical outlier removal (isolated voxels: depth noise, flying pixels);
4. budget: at most `budget` anchors, chosen deterministically for spatial spread (below).

Confidence of an anchor, in [0, 1]:
    (1 - exp(-n / 4)) * 1 / (1 + (r / 4 m)^2)
with n the number of raw pixels that fell into its voxel (counted as full-resolution
pixels, i.e. times stride^2) and r its mean range from the camera: well-supported, close
voxels are trusted most, as depth noise grows with range.

Budget selection: voxels are grouped into coarse cells of 2 x 2 x 2 voxels; every coarse
cell gives its most confident voxel first, then its second, and so on (ties broken by
voxel coordinates). Taking the first `budget` of that order thins dense regions before
losing any region, and is the same for the same input.
"""
from __future__ import annotations

import numpy as np
import open3d as o3d

from testbed.geometry import se2_matrix
from testbed.sensors.camera_model import Intrinsics, T_robot_camera, depth_to_points_optical
from testbed.sensors.floor_plane import Levelling, apply_levelling, floor_levelling

RANGE_SCALE_M = 4.0    # range at which the range factor of the confidence halves
SUPPORT_PIXELS = 4.0   # raw pixels per voxel for ~63 % of full support
COARSE = 2             # coarse cell side in voxels, for the budget's spatial spread


class SparseAnchors:
    def __init__(self, voxel_m: float = 0.1, budget: int = 1200, nb_neighbors: int = 8,
                 std_ratio: float = 2.0, min_z: float = 0.05, max_z: float = 2.0,
                 max_range: float = 8.0):
        self.voxel_m = float(voxel_m)
        self.budget = int(budget)
        self.nb_neighbors = int(nb_neighbors)
        self.std_ratio = float(std_ratio)
        self.min_z, self.max_z = float(min_z), float(max_z)
        self.max_range = float(max_range)

    def extract(self, depth: np.ndarray, K: Intrinsics, pose: tuple[float, float, float],
                cam_x: float, cam_z: float, stride: int = 1,
                levelling: Levelling | None = None, points=None) -> tuple[np.ndarray, np.ndarray]:
        """Anchors (N x 3 float64, estimated world frame) and their confidences (N,).
        levelling: this frame's (from self.levelling), when the caller has it already; points:
        self.robot_points of the same depth, stride and mount, likewise."""
        p_world, rng = self._points(depth, K, pose, cam_x, cam_z, stride, levelling, points)
        if len(p_world) == 0:
            return np.zeros((0, 3)), np.zeros(0)
        pts, rng_mean, count = self._voxelise(p_world, rng)
        keep = self._inliers(pts)
        pts, rng_mean, count = pts[keep], rng_mean[keep], count[keep] * stride ** 2
        conf = (1.0 - np.exp(-count / SUPPORT_PIXELS)) / (1.0 + (rng_mean / RANGE_SCALE_M) ** 2)
        order = self._budget_order(pts, conf)
        return pts[order], conf[order]

    # ------------------------------------------------------------------ steps

    def levelling(self, depth: np.ndarray, K: Intrinsics, cam_x: float, cam_z: float,
                  stride: int = 1, points=None) -> Levelling | None:
        """The floor levelling of this frame's cloud (sensors/floor_plane.py), for extract and
        for the frame's edges (perception/edges.py: edge_bev), which see too little floor.
        points: self.robot_points of the same arguments, when the caller has them already."""
        p_robot = (points or self.robot_points(depth, K, cam_x, cam_z, stride))[0]
        return floor_levelling(p_robot)

    def robot_points(self, depth, K, cam_x, cam_z, stride):
        """Valid points within range in the robot frame, and their range from the camera."""
        p_cam = depth_to_points_optical(np.asarray(depth), K, stride)
        rng = np.linalg.norm(p_cam, axis=1)
        near = rng <= self.max_range
        p_cam, rng = p_cam[near], rng[near]
        T = T_robot_camera(cam_x, cam_z)
        return p_cam @ T[:3, :3].T + T[:3, 3], rng

    def _points(self, depth, K, pose, cam_x, cam_z, stride, levelling=None, points=None):
        """Valid points in the estimated world frame, levelled on the floor, and their range
        from the camera."""
        p_robot, rng = points or self.robot_points(depth, K, cam_x, cam_z, stride)
        if levelling is None:
            levelling = floor_levelling(p_robot)
        p_robot = apply_levelling(p_robot, levelling)
        T = se2_matrix(*pose)
        p_world = p_robot @ T[:3, :3].T + T[:3, 3]
        band = (p_world[:, 2] > self.min_z) & (p_world[:, 2] < self.max_z)
        return p_world[band], rng[band]

    def _voxelise(self, p_world: np.ndarray, rng: np.ndarray):
        """Open3D voxel means, with each voxel's mean range (carried through the averaged
        colour channel) and raw point count (the same voxel grid, counted in numpy)."""
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p_world))
        colour = np.zeros_like(p_world)
        colour[:, 0] = rng
        pcd.colors = o3d.utility.Vector3dVector(colour)
        down = pcd.voxel_down_sample(self.voxel_m)
        pts = np.asarray(down.points)
        rng_mean = np.asarray(down.colors)[:, 0].copy()
        # Open3D's grid starts half a voxel below the cloud's minimum bound
        lo = p_world.min(axis=0) - 0.5 * self.voxel_m
        raw_keys = self._keys(np.floor((p_world - lo) / self.voxel_m))
        out_keys = self._keys(np.floor((pts - lo) / self.voxel_m))
        uniq, counts = np.unique(raw_keys, return_counts=True)
        at = np.clip(np.searchsorted(uniq, out_keys), 0, len(uniq) - 1)
        count = np.where(uniq[at] == out_keys, counts[at], 1).astype(np.float64)
        # canonical order (voxel coordinates), independent of Open3D's hash-map order
        order = np.lexsort(np.floor(pts / self.voxel_m).T[::-1])
        return pts[order], rng_mean[order], count[order]

    @staticmethod
    def _keys(ijk: np.ndarray) -> np.ndarray:
        """One int64 per voxel index triple (21 bits per axis)."""
        ijk = ijk.astype(np.int64) & 0x1FFFFF
        return (ijk[:, 0] << 42) | (ijk[:, 1] << 21) | ijk[:, 2]

    def _inliers(self, pts: np.ndarray) -> np.ndarray:
        """Indices kept by statistical outlier removal (all, when too few to judge)."""
        if len(pts) <= self.nb_neighbors:
            return np.arange(len(pts))
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        _, ind = pcd.remove_statistical_outlier(self.nb_neighbors, self.std_ratio)
        return np.sort(np.asarray(ind, dtype=np.int64))

    def _budget_order(self, pts: np.ndarray, conf: np.ndarray) -> np.ndarray:
        """All indices when within budget, else the first `budget` of the spread order."""
        n = len(pts)
        if n <= self.budget:
            return np.arange(n)
        vox = np.floor(pts / self.voxel_m).astype(np.int64)
        cell = self._keys(np.floor_divide(vox, COARSE))
        # within each coarse cell: most confident first (then voxel order)
        by_cell = np.lexsort((np.arange(n), -conf, cell))
        sorted_cell = cell[by_cell]
        start = np.r_[0, np.flatnonzero(np.diff(sorted_cell)) + 1]
        rank = np.arange(n) - np.repeat(start, np.diff(np.r_[start, n]))
        rank_of = np.empty(n, np.int64)
        rank_of[by_cell] = rank
        # round robin over cells: rank first, then confidence, then voxel order
        order = np.lexsort((np.arange(n), -conf, rank_of))
        return order[: self.budget]


def surface_distance(points: np.ndarray, boxes, include_floor: bool = False) -> np.ndarray:
    """Distance of each point to the nearest surface of the axis-aligned boxes
    (xmin, ymin, zmin, xmax, ymax, zmax); the floor plane z = 0 counts only with
    include_floor. For scoring "anchors lie on true surfaces"."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 1, 3)
    B = np.asarray(boxes, dtype=np.float64).reshape(1, -1, 6)
    lo, hi = B[..., :3], B[..., 3:]
    outside = np.linalg.norm(np.maximum(np.maximum(lo - P, P - hi), 0.0), axis=2)
    inside_depth = np.minimum(P - lo, hi - P).min(axis=2)
    inside = inside_depth >= 0
    d = np.where(inside, inside_depth, outside)
    d = d.min(axis=1) if d.shape[1] else np.full(len(P), np.inf)
    if include_floor:
        d = np.minimum(d, np.abs(P[:, 0, 2]))
    return d
