"""Structural semantics: image edge maps and their bird's-eye (BEV) 1-bit mask.

- `gt_edges`: ground-truth edges from the segmentation mask and clean depth, for training and
  scoring edge models. Object outlines, depth discontinuities and surface creases are edges;
  texture (colour) is not.
- `edge_bev`: edge pixels lifted to 3D with depth, moved into the robot's *estimated* world
  frame and rasterised into a world-aligned grid. Index convention as the occupancy grid:
  mask[i, j] covers x in [x0 + i*cell, x0 + (i+1)*cell), y in [y0 + j*cell, y0 + (j+1)*cell).
- `canny_edges`: a classical baseline edge source.
"""
from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from testbed.geometry import se2_matrix
from testbed.sensors.camera_model import Intrinsics, T_robot_camera, pixel_grid
from testbed.sensors.floor_plane import Levelling, apply_levelling

ORIGIN_SNAP = 8  # grid origins are multiples of ORIGIN_SNAP cells


@lru_cache(maxsize=8)
def _rays(K: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Cached normalised ray coordinates (read-only) for one camera."""
    xn, yn = pixel_grid(K)
    xn.flags.writeable = yn.flags.writeable = False
    return xn, yn


def _points_optical(depth: np.ndarray, K: Intrinsics) -> np.ndarray:
    """HxWx3 points in the optical frame, NaN where depth is invalid."""
    xn, yn = _rays(K)
    d = np.where(depth > 0, depth, np.nan).astype(np.float64)
    return np.stack([xn * d, yn * d, d], axis=-1)


# ---------------------------------------------------------------- ground truth edges

def _mark_nearer(pair: np.ndarray, near: np.ndarray, axis: int) -> np.ndarray:
    """For flagged neighbour pairs along `axis`, mark only the nearer pixel of each pair:
    the occluding side owns an outline, which keeps edges one pixel thin."""
    out = np.zeros(near.shape, bool)
    a = near[:, :-1] if axis == 1 else near[:-1]
    b = near[:, 1:] if axis == 1 else near[1:]
    first = pair & (a <= b)
    second = pair & ~(a <= b)
    if axis == 1:
        out[:, :-1] |= first
        out[:, 1:] |= second
    else:
        out[:-1] |= first
        out[1:] |= second
    return out


def _seg_edges(seg: np.ndarray, near: np.ndarray) -> np.ndarray:
    return (_mark_nearer(seg[:, 1:] != seg[:, :-1], near, 1)
            | _mark_nearer(seg[1:] != seg[:-1], near, 0))


def _jump_pairs(depth: np.ndarray, depth_jump: float, axis: int) -> np.ndarray:
    """Neighbour pairs along `axis` across a depth discontinuity.

    A jump counts when it exceeds depth_jump (absolute up to 1 m, relative beyond) and its
    inverse-depth step is more than twice the steps on both sides. Inverse depth is affine in
    the pixel coordinates on any plane, so a floor seen at a grazing angle (large but regular
    depth steps) is not a discontinuity, and neither is a surface a pixel or two wide."""
    d = np.moveaxis(np.where(depth > 0, depth, np.nan).astype(np.float64), axis, -1)
    step = np.diff(d, axis=-1)
    big = np.abs(step) > depth_jump * np.maximum(1.0, np.fmin(d[..., 1:], d[..., :-1]))
    w = 1.0 / d
    s = np.abs(np.diff(w, axis=-1))
    pad = np.full(s.shape[:-1] + (1,), np.nan)
    prev = np.concatenate([pad, s[..., :-1]], axis=-1)
    nxt = np.concatenate([s[..., 1:], pad], axis=-1)
    side = np.fmax(np.nan_to_num(prev, nan=0.0), np.nan_to_num(nxt, nan=0.0))  # unknown: 0
    pair = big & (s > 2.0 * side + 1e-9)
    return np.moveaxis(pair, -1, axis)


def _kink_along(P: np.ndarray, crease_deg: float, axis: int) -> np.ndarray:
    """Pixels where the 3D polyline of a row (axis=1) or column (axis=0) bends by more than
    crease_deg, kept only at the sharpest pixel of each bend (non-maximum suppression along
    the scan). A row of pixels samples a plane through the camera centre, so it traces a
    straight line on any planar surface and bends only at creases and discontinuities."""
    Q = np.moveaxis(P, axis, 1)                      # H' x W' x 3, scanning along dim 1
    e = np.diff(Q, axis=1)
    e1, e2 = e[:, :-1], e[:, 1:]
    n1, n2 = np.einsum("...k,...k->...", e1, e1), np.einsum("...k,...k->...", e2, e2)
    cos = np.einsum("...k,...k->...", e1, e2) / (np.sqrt(n1 * n2) + 1e-12)
    ang = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    ang = np.nan_to_num(ang, nan=0.0)
    ang = np.pad(ang, ((0, 0), (1, 1)))              # one value per pixel, 0 at the borders
    left = np.pad(ang[:, :-1], ((0, 0), (1, 0)))
    right = np.pad(ang[:, 1:], ((0, 0), (0, 1)))
    keep = (ang > crease_deg) & (ang >= left) & (ang > right)
    return np.moveaxis(keep, 1, axis)


def gt_edges(seg: np.ndarray, depth: np.ndarray, K: Intrinsics, depth_jump: float = 0.1,
             crease_deg: float = 30.0) -> np.ndarray:
    """Ground-truth edge map (bool HxW, about one pixel thin) from segmentation and depth.

    Edges are object boundaries (segmentation label changes, marked on the nearer side),
    depth discontinuities, and creases: the back-projected surface bends by more than
    crease_deg along an image row or column. Colour never enters: texture edges are not
    edges."""
    depth = np.asarray(depth, dtype=np.float32)
    near = np.where(np.isfinite(depth) & (depth > 0), depth, np.inf)
    outline = _seg_edges(np.asarray(seg), near)
    outline |= _mark_nearer(_jump_pairs(depth, depth_jump, 1), near, 1)
    outline |= _mark_nearer(_jump_pairs(depth, depth_jump, 0), near, 0)
    P = _points_optical(depth, K)
    crease = _kink_along(P, crease_deg, 1) | _kink_along(P, crease_deg, 0)
    # creases right beside an outline are the same edge seen twice: keep the outline only
    beside = cv2.dilate(outline.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    return outline | (crease & ~beside)


# ---------------------------------------------------------------- bird's-eye mask

def bev_origin(xy: tuple[float, float], grid: int = 256, cell: float = 0.05) -> tuple[float, float]:
    """Lower-left corner of the grid centred near xy, snapped to multiples of
    ORIGIN_SNAP * cell so masks from nearby poses share cell boundaries."""
    snap = ORIGIN_SNAP * cell
    half = grid * cell / 2
    x0 = round((xy[0] - half) / snap) * snap
    y0 = round((xy[1] - half) / snap) * snap
    return float(x0), float(y0)


def edge_bev(edge_prob: np.ndarray, depth: np.ndarray, K: Intrinsics,
             pose: tuple[float, float, float], cam_x: float, cam_z: float, threshold: float,
             grid: int = 256, cell: float = 0.05, z_min: float = 0.05, z_max: float = 2.0,
             max_range: float = 8.0, levelling: Levelling | None = None) -> tuple[np.ndarray, tuple[float, float]]:
    """Bird's-eye edge mask in the estimated world frame.

    Pixels with edge_prob > threshold and valid depth are lifted to 3D and kept at obstacle
    heights (z_min < z < z_max: floor texture edges and the far ceiling drop out) and within
    max_range of the camera (the far-plane background of a clean render is not a surface).
    levelling: the frame's floor levelling (SparseAnchors.levelling), so that a base pitched
    by its load does not lift far floor edges over z_min; None: a level camera. Returns
    (mask bool grid x grid indexed [i along x, j along y], origin (x0, y0))."""
    origin = bev_origin(pose[:2], grid, cell)
    mask = np.zeros((grid, grid), bool)
    depth = np.asarray(depth)
    sel = (np.asarray(edge_prob) > threshold) & np.isfinite(depth) & (depth > 0)
    if not sel.any():
        return mask, origin
    xn, yn = _rays(K)
    d = depth[sel].astype(np.float64)
    p_cam = np.stack([xn[sel] * d, yn[sel] * d, d], axis=1)
    p_cam = p_cam[np.einsum("ij,ij->i", p_cam, p_cam) <= max_range ** 2]
    T = T_robot_camera(cam_x, cam_z)
    p_robot = apply_levelling(p_cam @ T[:3, :3].T + T[:3, 3], levelling)
    T = se2_matrix(*pose)
    p_world = p_robot @ T[:3, :3].T + T[:3, 3]
    p_world = p_world[(p_world[:, 2] > z_min) & (p_world[:, 2] < z_max)]
    ij = np.floor((p_world[:, :2] - origin) / cell).astype(np.int64)
    ok = ((ij >= 0) & (ij < grid)).all(axis=1)
    mask[ij[ok, 0], ij[ok, 1]] = True
    return mask, origin


def bev_cells_to_world(mask: np.ndarray, origin: tuple[float, float], cell: float) -> np.ndarray:
    """Nx2 world coordinates of the centres of the set cells of a BEV mask."""
    i, j = np.nonzero(mask)
    return np.stack([origin[0] + (i + 0.5) * cell, origin[1] + (j + 0.5) * cell], axis=1)


# ---------------------------------------------------------------- baseline

def canny_edges(rgb: np.ndarray, low: float = 50, high: float = 150) -> np.ndarray:
    """Canny on the grayscale image as a float32 map in {0, 1} (a baseline edge source)."""
    gray = cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2GRAY)
    return (cv2.Canny(gray, low, high) > 0).astype(np.float32)
