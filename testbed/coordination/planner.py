"""Global path planning on an occupancy grid: one Dijkstra run (scipy, in C) from the robot
gives the cost to every cell, so frontier choice and the path come from the same search."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from testbed.coordination.grid import OccupancyGrid

UNKNOWN_COST = 1.3     # planning through unknown space is allowed, a little dearer
NEAR_COST = 2.0        # extra cost next to obstacles keeps paths in the middle of aisles
_STEPS = [(1, 0), (0, 1), (1, 1), (1, -1)]


@dataclass
class CostMap:
    """Distances and predecessors from one start cell."""
    grid_shape: tuple[int, int]
    dist: np.ndarray          # nx x ny metres-equivalent cost, inf unreachable
    pred: np.ndarray          # flat predecessor index, -9999 none
    start: tuple[int, int]
    cell: float

    def path_to(self, goal: tuple[int, int]) -> np.ndarray | None:
        nx, ny = self.grid_shape
        g = goal[0] * ny + goal[1]
        if not np.isfinite(self.dist[goal]):
            return None
        cells = []
        s = self.start[0] * ny + self.start[1]
        while g != s and g >= 0:
            cells.append(g)
            g = self.pred.flat[g]
        cells.append(s)
        cells = np.array(cells[::-1])
        return (np.stack([cells // ny, cells % ny], axis=1) + 0.5) * self.cell

    def nearest_reachable(self, centre_xy, radius: float, closest_to_centre: bool = False) -> tuple[int, int] | None:
        """A reachable cell within radius of a point: the cheapest to reach (next to a target),
        or with closest_to_centre the one nearest the point (a slot in the depot)."""
        nx, ny = self.grid_shape
        ci, cj = int(centre_xy[0] / self.cell), int(centre_xy[1] / self.cell)
        r = int(np.ceil(radius / self.cell))
        i0, i1 = max(ci - r, 0), min(ci + r + 1, nx)
        j0, j1 = max(cj - r, 0), min(cj + r + 1, ny)
        if i0 >= i1 or j0 >= j1:
            return None
        ii, jj = np.mgrid[i0:i1, j0:j1]
        gap = np.hypot((ii + 0.5) * self.cell - centre_xy[0], (jj + 0.5) * self.cell - centre_xy[1])
        reach = self.dist[i0:i1, j0:j1]
        ok = (gap <= radius) & np.isfinite(reach)
        if not ok.any():
            return None
        d = np.where(ok, gap if closest_to_centre else reach, np.inf)
        k = np.argmin(d)
        return int(ii.flat[k]), int(jj.flat[k])


def cell_costs(grid: OccupancyGrid, inflate_m: float, extra_blocked: np.ndarray | None = None,
               extra_cost: np.ndarray | None = None) -> np.ndarray:
    """Per-cell traversal cost; inf where blocked. extra_blocked and extra_cost (added per
    cell) are dynamic obstacles: teammates."""
    blocked = grid.inflated(inflate_m)
    cost = np.where(grid.known(), 1.0, UNKNOWN_COST)
    near = ndimage.binary_dilation(blocked, iterations=2)
    cost = cost + NEAR_COST * (near & ~blocked)
    if extra_blocked is not None:
        blocked |= extra_blocked
    if extra_cost is not None:
        cost = cost + extra_cost
    cost[blocked] = np.inf
    return cost


def plan_from(grid: OccupancyGrid, start_xy, cost: np.ndarray, free_radius_m: float = 0.4) -> CostMap:
    nx, ny = cost.shape
    si, sj = (int(np.clip(start_xy[0] / grid.cell, 0, nx - 1)), int(np.clip(start_xy[1] / grid.cell, 0, ny - 1)))
    cost = cost.copy()
    # the robot stands where it stands: clear a disk around it so it can always leave
    r = int(np.ceil(free_radius_m / grid.cell))
    i0, i1, j0, j1 = max(si - r, 0), min(si + r + 1, nx), max(sj - r, 0), min(sj + r + 1, ny)
    patch = cost[i0:i1, j0:j1]
    patch[~np.isfinite(patch)] = 3.0
    ok = np.isfinite(cost)
    flat = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, w = [], [], []
    for di, dj in _STEPS:
        a = (slice(max(-di, 0), nx - max(di, 0)), slice(max(-dj, 0), ny - max(dj, 0)))
        b = (slice(a[0].start + di, a[0].stop + di), slice(a[1].start + dj, a[1].stop + dj))
        both = ok[a] & ok[b]
        length = np.hypot(di, dj) * grid.cell
        weight = length * 0.5 * (cost[a] + cost[b])
        for src, dst in ((a, b), (b, a)):
            rows.append(flat[src][both])
            cols.append(flat[dst][both])
            w.append(weight[both])
    g = csr_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(nx * ny, nx * ny))
    dist, pred = dijkstra(g, indices=si * ny + sj, return_predecessors=True)
    return CostMap((nx, ny), dist.reshape(nx, ny), pred.reshape(nx, ny), (si, sj), grid.cell)


def simplify(path: np.ndarray, spacing: float = 0.4) -> np.ndarray:
    """Resample a cell path to waypoints about `spacing` apart (keeps the last point)."""
    if path is None or len(path) < 2:
        return path
    seg = np.hypot(*np.diff(path, axis=0).T)
    s = np.concatenate([[0], np.cumsum(seg)])
    targets = np.append(np.arange(spacing, s[-1], spacing), s[-1])
    return np.stack([np.interp(targets, s, path[:, 0]), np.interp(targets, s, path[:, 1])], axis=1)
