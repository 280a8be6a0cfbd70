"""Teammates in a camera frame, found by their paint.

Robots of the team share one body colour (urdf/diffbot.urdf, a saturated orange) that nothing
else in the warehouse has: pallets and shelves are browner and duller. A robot that sees a
teammate must keep it out of its scan registration (KISS-ICP would align its map to a moving
body) and out of what it maps and sends; it knows its own colour, so it masks that colour.
Shading scales value, not hue or saturation, so hue and saturation gates suffice."""
from __future__ import annotations

import cv2
import numpy as np

TEAM_HUE_DEG = 33.75      # the body colour (0.9, 0.55, 0.1) in HSV
HUE_TOL_DEG = 6.0
MIN_SAT = 0.75            # pallets (0.57) and shelves (0.36) stay below
MIN_VAL = 0.15
GROW_PX = 1               # the blurred rim of a body carries depth from it too


def team_mask(rgb: np.ndarray) -> np.ndarray:
    """bool HxW: pixels of the team's body colour, grown by GROW_PX."""
    hsv = cv2.cvtColor(np.asarray(rgb, dtype=np.float32) / 255.0, cv2.COLOR_RGB2HSV)
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    d = np.abs(h - TEAM_HUE_DEG)
    mask = (np.minimum(d, 360.0 - d) <= HUE_TOL_DEG) & (s >= MIN_SAT) & (v >= MIN_VAL)
    if GROW_PX and mask.any():
        k = 2 * GROW_PX + 1
        mask = cv2.dilate(mask.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool)
    return mask
