"""Target detections in a camera frame. `ideal_detections` reads the segmentation mask and
true positions (the --perception ideal ablation); the realistic detector is colour-based and
never touches the mask."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Detection:
    label: str
    xyz: np.ndarray        # position in the map frame (true world in ideal, estimated in realistic)
    sigma: float           # position standard deviation [m]
    pixels: int
    truth: int = -1        # index of the true target, for scoring only


def ideal_detections(seg: np.ndarray, target_ids: list[int], labels: list[str],
                     positions: np.ndarray, floor_mask: np.ndarray, eye: np.ndarray,
                     max_range: float, min_pixels: int = 4) -> list[Detection]:
    """Targets visible in the mask, on the floor (not carried or delivered), within range."""
    ids, counts = np.unique(seg, return_counts=True)
    seen = dict(zip(ids.tolist(), counts.tolist()))
    out = []
    for k, tid in enumerate(target_ids):
        n = seen.get(tid, 0)
        if n < min_pixels or not floor_mask[k]:
            continue
        if np.linalg.norm(positions[k, :2] - eye[:2]) > max_range:
            continue
        out.append(Detection(labels[k], positions[k].copy(), 0.01, n, truth=k))
    return out
