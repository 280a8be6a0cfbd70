"""Realistic target detection from RGB-D by colour; never reads the segmentation mask.

Pixels are classified in HSV. PyBullet's TinyRenderer shades a face by scaling its colour
(ambient plus diffuse: about 0.6 to 1.0 of it), and exposure gain scales it again, so hue
and saturation stay put while value changes: a pixel matches a label when it is vivid
enough for its hue to mean something (saturation, value and chroma floors), its hue is
within the label's tolerance and its saturation not far below the label's (label colours
are RGB or RGBA in [0, 1]). Each label's hue tolerance is half the hue distance to the
nearest other label or known distractor colour (robot orange, shelf brown, pallet), capped
at MAX_HUE_TOL_DEG, so an orange robot or brown shelf cannot pass for red or yellow.
A light blur before the conversion averages out additive sensor noise.

Per connected component (blob) of one label, using only its pixels with valid depth:
1. depth inliers: pixels within one target size of the blob's depth mode (small far blobs
   pick up a near occluder's or the background's depth at their rim);
2. height span: each pixel row's height above the floor at that row's median depth
   (per-row medians: depth noise scatters the per-pixel heights of a floor plate seen at
   a grazing angle), 10th to 90th percentile over the rows;
3. rejected when the blob does not rise to target_size / 2 (the green depot plate on the
   floor), its lowest row is above 1.1 sizes (a target carried on a robot, ~0.45 m) or its
   highest above 2 sizes, its centre is beyond max_range, or its image extent at its depth
   is far larger or smaller than one target;
4. position: the inliers' mean pixel at their median depth is the visible near surface,
   pushed back by target_size / 2 along the horizontal viewing ray to the box centre
   (estimated world frame); z is the middle of the height span;
5. sigma = 0.02 + 0.02 * range [m] (depth noise and a pixel's footprint grow with range),
   doubled when the blob touches the image border (cut off, its centroid biased).
"""
from __future__ import annotations

import cv2
import numpy as np

from testbed.perception.detection import Detection
from testbed.geometry import se2_matrix
from testbed.sensors.camera_model import Intrinsics, T_robot_camera

# scene colours a target must not be mistaken for (see testbed/sim/world.py, diffbot.urdf)
DISTRACTOR_COLOURS = {
    "robot": (0.9, 0.55, 0.1), "shelf": (0.55, 0.45, 0.35), "pallet": (0.7, 0.55, 0.3),
}
MAX_HUE_TOL_DEG = 15.0
SAT_TOL = 0.25         # saturation may fall this far below the label's (blur at the rim)
MIN_SAT = 0.5          # greys, walls, floor and shelves stay below (for vivid label colours)
MIN_VAL = 0.08         # too dark to tell a hue (wheels, deep shadow)
MIN_CHROMA = 0.1       # max - min channel: below it, sensor noise decides the hue
STANDING = 0.5         # a box's blob reaches this fraction of its size above the floor,
LOWEST_MAX = 1.1       # its lowest row is below this (a carried box's is ~1.3 sizes up)
HIGHEST_MAX = 2.0      # and its highest row below this, in sizes above the floor
MAX_EXTENT = 3.0       # a blob wider or taller than this many sizes is no target
MIN_EXTENT = 0.3       # nor one narrower and shorter than this fraction of a size
SIGMA_0, SIGMA_PER_M = 0.02, 0.02


def _hue_sat(rgb: tuple) -> tuple[float, float]:
    px = np.array([[rgb[:3]]], dtype=np.float32)
    h, s, _ = cv2.cvtColor(px, cv2.COLOR_RGB2HSV)[0, 0]
    return float(h), float(s)


def _hue_dist(a, b):
    """Angular distance of hues in degrees, both in [0, 360)."""
    d = np.abs(np.asarray(a) - np.asarray(b))
    return np.minimum(d, 360.0 - d)


class ColourDetector:
    def __init__(self, labels: list[str], colours: dict, min_pixels: int = 4,
                 max_range: float = 6.0):
        self.labels = list(labels)
        self.min_pixels = int(min_pixels)
        self.max_range = float(max_range)
        hs = [_hue_sat(colours[lb]) for lb in self.labels]
        self.hue = np.array([h for h, _ in hs], dtype=np.float32)
        sat = np.array([s for _, s in hs], dtype=np.float32)
        # a dull label colour (possible for hashed labels) lowers its own floor, at the risk
        # of matching more of the scene
        self.sat_min = np.minimum(np.maximum(MIN_SAT, sat - SAT_TOL), 0.8 * sat)
        rivals = [_hue_sat(c)[0] for c in DISTRACTOR_COLOURS.values()]
        self.hue_tol = np.empty(len(hs), np.float32)
        for k, h in enumerate(self.hue):
            others = rivals + [x for j, x in enumerate(self.hue) if j != k]
            self.hue_tol[k] = np.clip(0.5 * _hue_dist(h, others).min(), 1.0, MAX_HUE_TOL_DEG)

    # ------------------------------------------------------------------ pixels

    def classify(self, rgb: np.ndarray) -> np.ndarray:
        """Label index per pixel (int8 HxW), -1 where no target colour matches."""
        img = cv2.GaussianBlur(np.asarray(rgb, dtype=np.float32) / 255.0, (3, 3), 0.8)
        hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
        h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
        out = np.full(h.shape, -1, np.int8)
        # only vivid pixels can be targets; hue is meaningless on greys and in the dark
        s_min = self.sat_min.min() if len(self.labels) else np.inf
        cand = np.flatnonzero((s >= s_min) & (v >= MIN_VAL) & (s * v >= MIN_CHROMA))
        if len(cand) == 0:
            return out
        hc, sc = h.ravel()[cand, None], s.ravel()[cand, None]
        dist = _hue_dist(hc, self.hue) / self.hue_tol               # N x L
        ok = (dist <= 1.0) & (sc >= self.sat_min)
        dist = np.where(ok, dist, np.inf)
        best = dist.argmin(axis=1)
        hit = ok.any(axis=1)
        out.ravel()[cand[hit]] = best[hit]
        return out

    # ------------------------------------------------------------------ detections

    def detect(self, rgb: np.ndarray, depth: np.ndarray, K: Intrinsics,
               pose: tuple[float, float, float], cam_x: float, cam_z: float,
               target_size: float = 0.25, label: np.ndarray | None = None) -> tuple[list[Detection], np.ndarray]:
        """Detections (map frame = estimated world, truth=-1) and the mask of target pixels:
        every target-coloured blob that stands above the floor, carried ones included (they
        are targets, not obstacles); the depot plate is not in it. label: classify(rgb), if
        the caller already has it."""
        depth = np.asarray(depth, dtype=np.float32)
        label = self.classify(rgb) if label is None else label
        mask = np.zeros(label.shape, bool)
        if not (label >= 0).any():
            return [], mask
        T_world_cam = se2_matrix(*pose) @ T_robot_camera(cam_x, cam_z)
        valid = np.isfinite(depth) & (depth > 0)
        dets = []
        for k in np.unique(label[label >= 0]):
            name = self.labels[k]
            n, comp, stats, _ = cv2.connectedComponentsWithStats(
                (label == k).astype(np.uint8), connectivity=8)
            for c in range(1, n):
                if stats[c, cv2.CC_STAT_AREA] < self.min_pixels:
                    continue
                blob = comp == c
                rows, cols = np.nonzero(blob & valid)
                if len(rows) < max(2, self.min_pixels // 2):
                    continue
                det, standing = self._blob(name, rows, cols, depth[rows, cols], K, T_world_cam,
                                           target_size)
                if standing:
                    mask |= blob
                if det is not None:
                    dets.append(det)
        return dets, mask

    def _blob(self, name, rows, cols, d, K, T_world_cam, size):
        """(Detection or None, whether the blob stands above the floor) from the blob's
        pixels with valid depth: rows, cols and depths d."""
        keep = self._depth_inliers(d, size)
        rows, cols, d = rows[keep], cols[keep], d[keep]
        z_lo, z_hi = np.percentile(self._row_heights(rows, d, K, T_world_cam[2, 3]), [10, 90])
        if z_hi < STANDING * size:   # flat on the floor: the depot plate, not a box
            return None, False
        if z_lo > LOWEST_MAX * size or z_hi > HIGHEST_MAX * size:   # carried (or no box)
            return None, True
        depth = float(np.median(d))
        ray = np.array([(cols.mean() - K.cx) / K.fx, (rows.mean() - K.cy) / K.fy, 1.0])
        surface = T_world_cam[:3, :3] @ (ray * depth) + T_world_cam[:3, 3]
        horiz = surface[:2] - T_world_cam[:2, 3]
        rng = float(np.linalg.norm(horiz))
        if rng < 1e-6 or rng + 0.5 * size > self.max_range:
            return None, True
        if not self._plausible_size(rows, cols, depth, K, size):
            return None, True
        centre = np.array([*(surface[:2] + 0.5 * size * horiz / rng),   # near face -> centre
                           0.5 * (z_lo + z_hi)])
        rng += 0.5 * size
        sigma = SIGMA_0 + SIGMA_PER_M * rng
        if rows.min() == 0 or cols.min() == 0 or rows.max() == K.height - 1 or cols.max() == K.width - 1:
            sigma *= 2.0
        return Detection(name, centre, sigma, len(rows), truth=-1), True

    @staticmethod
    def _depth_inliers(d, size) -> np.ndarray:
        """Pixels within one size of the blob's depth mode (the depth with the most pixels
        within half a size). Small far blobs pick up a near occluder's or the background's
        depth at their rim, where a median would land on the wrong surface."""
        s = np.sort(d)
        support = np.searchsorted(s, s + 0.5 * size, "right") - np.searchsorted(s, s - 0.5 * size)
        best = np.flatnonzero(support == support.max())
        mode = s[best[np.argmin(np.abs(s[best] - np.median(s)))]]   # ties: nearest the median
        return np.abs(d - mode) <= size

    @staticmethod
    def _row_heights(rows, d, K, cam_h) -> np.ndarray:
        """Height above the floor of each image row of a blob, at that row's median depth
        (the camera is level: height = cam_h - y_n * depth). Per-row medians keep depth
        noise from scattering the heights of a floor plate seen at a grazing angle."""
        order = np.lexsort((d, rows))
        rows, d = rows[order], d[order]
        start = np.r_[0, np.flatnonzero(np.diff(rows)) + 1]
        count = np.diff(np.r_[start, len(rows)])
        med = 0.5 * (d[start + (count - 1) // 2] + d[start + count // 2])
        return cam_h - (rows[start] - K.cy) / K.fy * med

    @staticmethod
    def _plausible_size(rows, cols, d, K, size) -> bool:
        """The blob's larger image extent, in metres at depth d, fits one target: at most
        MAX_EXTENT sizes (a wall or shelf of the colour) and at least MIN_EXTENT of a size
        (a few rim pixels of a far target that took a near occluder's depth)."""
        width = (cols.max() - cols.min() + 1) * d / K.fx
        height = (rows.max() - rows.min() + 1) * d / K.fy
        return MIN_EXTENT * size <= max(width, height) <= MAX_EXTENT * size
