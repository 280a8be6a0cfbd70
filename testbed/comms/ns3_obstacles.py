"""What stands between two robots: for every pair, the number of obstacle footprints
(axis-aligned rectangles in the floor plan) that the straight line between them crosses.
ns-3 adds channel.ns3_obstacle_loss_db per crossing to the pair's path loss (ns3_channel.py).

Pure numpy: one slab test (Liang-Barsky) of every pair's segment against every rectangle."""
from __future__ import annotations

import numpy as np


def blocking_rects(boxes, antenna_z_m: float) -> np.ndarray:
    """(R, 4) xmin, ymin, xmax, ymax of the boxes taller than the antennas (a pallet below
    them does not block the line of sight)."""
    rects = [(b.x - b.sx / 2, b.y - b.sy / 2, b.x + b.sx / 2, b.y + b.sy / 2) for b in boxes if b.height > antenna_z_m]
    return np.array(rects, float).reshape(-1, 4)


def crossings(points, rects: np.ndarray) -> np.ndarray:
    """(n, n) symmetric counts: how many rectangles the segment points[i]-points[j] crosses
    (touching a corner or an edge counts); 0 on the diagonal. points: (n, 2+) metres."""
    p = np.asarray(points, float)[:, :2]
    n = len(p)
    if n == 0 or len(rects) == 0:
        return np.zeros((n, n), int)
    a = p[:, None, None, :]                          # segment start (n, 1, 1, 2)
    d = (p[None, :, :] - p[:, None, :])[:, :, None, :]   # segment direction (n, n, 1, 2)
    lo, hi = rects[None, None, :, :2], rects[None, None, :, 2:]
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - a) / d, (hi - a) / d
    parallel = d == 0                                # inside the slab: any t; outside: none
    inside = (a >= lo) & (a <= hi)
    t_near = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    t_far = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    enter, leave = t_near.max(axis=-1), t_far.min(axis=-1)    # (n, n, R)
    hit = (enter <= leave) & (leave >= 0) & (enter <= 1)
    count = hit.sum(axis=-1)
    np.fill_diagonal(count, 0)
    return count
