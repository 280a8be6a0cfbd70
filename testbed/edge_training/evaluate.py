"""Edge-map evaluation: ODS / OIS F-scores with BSDS-style tolerance matching.

A probability map is thinned by non-maximum suppression, binarised at each threshold,
and its edge pixels are matched one-to-one to ground-truth edge pixels no farther apart
than 0.0075 x the image diagonal. The matching is an exact maximum bipartite matching
over the within-tolerance pairs, so the true-positive count is the same for predictions
(precision) and ground truth (recall).

Aggregation follows BSDS: ODS is the best F over thresholds of the counts summed over the
data set; OIS sums each image's counts at that image's best threshold.
"""
from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching
from scipy.spatial import cKDTree

MAX_DIST = 0.0075  # matching tolerance as a fraction of the image diagonal


def tolerance_px(shape: tuple[int, ...]) -> float:
    return MAX_DIST * float(np.hypot(shape[0], shape[1]))


def nms(prob: np.ndarray, sigma: float = 2.0) -> np.ndarray:
    """Non-maximum suppression of an edge map across its ridges.

    The ridge normal is the Hessian eigenvector with the lower eigenvalue, taken from a
    Gaussian-smoothed copy; a pixel survives when it is not below either (interpolated)
    neighbour along the normal. Suppressed pixels become 0.
    """
    p = np.ascontiguousarray(prob, dtype=np.float32)
    s = cv2.GaussianBlur(p, (0, 0), sigma)
    dxx = cv2.Sobel(s, cv2.CV_32F, 2, 0)
    dyy = cv2.Sobel(s, cv2.CV_32F, 0, 2)
    dxy = cv2.Sobel(s, cv2.CV_32F, 1, 1)
    # 0.5*atan2(...) is the direction of the higher eigenvalue; the normal is orthogonal.
    normal = 0.5 * np.arctan2(2 * dxy, dxx - dyy) + np.pi / 2
    dx, dy = np.cos(normal), np.sin(normal)
    ys, xs = np.mgrid[: p.shape[0], : p.shape[1]].astype(np.float32)
    keep = np.ones(p.shape, bool)
    for sign in (1, -1):
        neighbour = cv2.remap(p, xs + sign * dx, ys + sign * dy, cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REPLICATE)
        keep &= p >= neighbour
    return np.where(keep, p, 0).astype(np.float32)


def _candidate_pairs(pred_xy: np.ndarray, gt_xy: np.ndarray, tol_px: float):
    """Index pairs (pred, gt) of edge pixels within tol_px of each other."""
    if len(pred_xy) == 0 or len(gt_xy) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    pairs = cKDTree(pred_xy).sparse_distance_matrix(cKDTree(gt_xy), tol_px,
                                                    output_type="ndarray")
    return pairs["i"], pairs["j"]


def _n_matched(rows: np.ndarray, cols: np.ndarray, n_rows: int, n_cols: int) -> int:
    """Size of a maximum one-to-one matching in the bipartite graph given by its edges."""
    if len(rows) == 0:
        return 0
    graph = csr_matrix((np.ones(len(rows), bool), (rows, cols)), shape=(n_rows, n_cols))
    return int((maximum_bipartite_matching(graph, perm_type="column") >= 0).sum())


def match_edges(pred_bin: np.ndarray, gt_bin: np.ndarray,
                tol_px: float | None = None) -> tuple[int, int, int, int]:
    """Match binary edge maps one-to-one within tol_px (default 0.0075 x diagonal).

    Returns (tp_pred, n_pred, tp_gt, n_gt): matched and total predicted / ground-truth
    edge pixels (tp_pred == tp_gt for a one-to-one matching).
    """
    tol = tolerance_px(gt_bin.shape) if tol_px is None else tol_px
    pred_xy, gt_xy = np.argwhere(pred_bin), np.argwhere(gt_bin)
    rows, cols = _candidate_pairs(pred_xy, gt_xy, tol)
    tp = _n_matched(rows, cols, len(pred_xy), len(gt_xy))
    return tp, len(pred_xy), tp, len(gt_xy)


def _threshold_counts(thin: np.ndarray, gt_bin: np.ndarray, thresholds: np.ndarray,
                      tol_px: float) -> np.ndarray:
    """(K, 4) match counts of `thin >= t` for each threshold t."""
    pred_xy = np.argwhere(thin >= thresholds.min())
    values = thin[tuple(pred_xy.T)]
    gt_xy = np.argwhere(gt_bin)
    rows, cols = _candidate_pairs(pred_xy, gt_xy, tol_px)  # once, for the loosest threshold
    counts = np.zeros((len(thresholds), 4), int)
    for k, t in enumerate(thresholds):
        kept = values >= t
        sel = kept[rows]
        tp = _n_matched(rows[sel], cols[sel], len(pred_xy), len(gt_xy))
        counts[k] = tp, kept.sum(), tp, len(gt_xy)
    return counts


def f_score(counts: np.ndarray) -> np.ndarray:
    """F from (..., 4) counts (tp_pred, n_pred, tp_gt, n_gt); empty denominators give 0."""
    tp_p, n_p, tp_g, n_g = np.moveaxis(np.asarray(counts, float), -1, 0)
    precision = np.divide(tp_p, n_p, out=np.zeros_like(tp_p), where=n_p > 0)
    recall = np.divide(tp_g, n_g, out=np.zeros_like(tp_g), where=n_g > 0)
    total = precision + recall
    return np.divide(2 * precision * recall, total, out=np.zeros_like(total), where=total > 0)


def _ods_ois(counts: np.ndarray) -> tuple[int, float, float]:
    """From (n_images, n_settings, 4) counts: (best setting index, ODS, OIS)."""
    f_dataset = f_score(counts.sum(0))
    best = int(np.argmax(f_dataset))
    best_per_image = np.argmax(f_score(counts), axis=1)
    ois_counts = counts[np.arange(len(counts)), best_per_image].sum(0)
    return best, float(f_dataset[best]), float(f_score(ois_counts))


def ods_ois(prob_maps: Sequence[np.ndarray], gts: Sequence[np.ndarray],
            thresholds: int | Sequence[float] = 99) -> dict:
    """ODS / OIS of edge-probability maps against ground-truth edges (nonzero = edge).

    Each map is thinned with `nms` before thresholding. thresholds: a count K (K evenly
    spaced values strictly inside (0, 1)) or the values themselves.
    """
    if np.isscalar(thresholds):
        thresholds = np.linspace(0, 1, int(thresholds) + 2)[1:-1]
    thresholds = np.asarray(thresholds, float)
    counts = []
    for prob, gt in zip(prob_maps, gts, strict=True):
        gt_bin = np.asarray(gt) > 0
        counts.append(_threshold_counts(nms(prob), gt_bin, thresholds,
                                        tolerance_px(gt_bin.shape)))
    best, ods, ois = _ods_ois(np.asarray(counts))
    return {"ods": ods, "ods_threshold": float(thresholds[best]), "ois": ois}


def canny_best(images_uint8: Sequence[np.ndarray], gts: Sequence[np.ndarray],
               highs: Sequence[int] = tuple(range(25, 251, 25)),
               low_ratios: Sequence[float] = (0.25, 0.5, 0.75)) -> dict:
    """Best ODS / OIS of cv2.Canny on grayscale over a grid of (low, high) thresholds.

    images_uint8: RGB (H,W,3) or grayscale (H,W) uint8 images. Returns the ODS, the OIS
    (each image at its best setting) and the ODS setting as thresholds=(low, high).
    """
    settings = [(ratio * high, high) for high in highs for ratio in low_ratios]
    counts = []
    for image, gt in zip(images_uint8, gts, strict=True):
        gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
        gt_bin = np.asarray(gt) > 0
        tol = tolerance_px(gt_bin.shape)
        counts.append([match_edges(cv2.Canny(gray, low, high) > 0, gt_bin, tol)
                       for low, high in settings])
    best, ods, ois = _ods_ois(np.asarray(counts))
    return {"ods": ods, "ois": ois, "thresholds": settings[best]}
