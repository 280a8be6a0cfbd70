"""Frontier exploration that spreads the team: each robot scores frontier clusters by its
path cost, the cluster's size, a penalty near teammates' positions and goals and one for
frontiers that teammates have already looked at."""
from __future__ import annotations

import numpy as np

from testbed.coordination.grid import OccupancyGrid
from testbed.coordination.planner import CostMap

SIZE_GAIN = 0.5
MIN_GOAL_DIST = 1.0


def choose_frontier(grid: OccupancyGrid, cm: CostMap, min_cells: int, others_xy: list,
                    spread_m: float, blacklist: list, searched=None,
                    searched_penalty: float = 0.0) -> tuple[float, float] | None:
    """The frontier cluster to explore, as the point of it nearest by path, or None. A
    cluster inside teammates' views (`searched`, a SearchedLayer) costs searched_penalty
    metres more in proportion to the share of it they looked at."""
    best, best_score = None, np.inf
    for cluster in grid.frontiers(min_cells):
        d = cm.dist[cluster[:, 0], cluster[:, 1]]
        ok = np.isfinite(d) & (d >= MIN_GOAL_DIST)
        if not ok.any():
            continue
        k = np.flatnonzero(ok)[np.argmin(d[ok])]
        xy = (cluster[k] + 0.5) * grid.cell
        if any(np.hypot(xy[0] - bx, xy[1] - by) < r for bx, by, r in blacklist):
            continue
        score = d[k] - SIZE_GAIN * np.sqrt(len(cluster))
        if searched is not None:
            score += searched_penalty * searched.fraction(cluster)
        for ox, oy in others_xy:
            score += 2.0 * max(0.0, spread_m - float(np.hypot(xy[0] - ox, xy[1] - oy)))
        if score < best_score:
            best, best_score = (float(xy[0]), float(xy[1])), score
    return best
