"""A robot's 2D occupancy grid in log-odds over the known boundary, fed by rays in the
robot's (estimated) world frame. Unknown = 0, free < 0, occupied > 0."""
from __future__ import annotations

from functools import cached_property

import numpy as np
from scipy import ndimage

L_FREE = -0.4
L_OCC = 0.85
L_MIN, L_MAX = -2.0, 3.5
KNOWN = 0.5       # |log-odds| above this counts as known
OCCUPIED = 0.6


class OccupancyGrid:
    def __init__(self, size: tuple[float, float], cell: float):
        self.cell = cell
        self.nx = int(np.ceil(size[0] / cell))
        self.ny = int(np.ceil(size[1] / cell))
        self.size = size
        self.logodds = np.zeros((self.nx, self.ny), dtype=np.float32)
        # the boundary is known: a ring of walls
        self.logodds[[0, -1], :] = L_MAX
        self.logodds[:, [0, -1]] = L_MAX
        self.version = 0

    # ------------------------------------------------------------------ indexing

    def index(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ij = np.floor(np.asarray(xy, dtype=np.float64) / self.cell).astype(np.int64)
        return ij[..., 0], ij[..., 1]

    def inside(self, i, j):
        return (i >= 0) & (i < self.nx) & (j >= 0) & (j < self.ny)

    def centre(self, i, j) -> np.ndarray:
        return (np.stack([i, j], axis=-1) + 0.5) * self.cell

    @cached_property
    def centres_xy(self) -> tuple[np.ndarray, np.ndarray]:
        """x and y of every cell's centre, each (nx, ny); the grid never changes shape."""
        i, j = np.indices((self.nx, self.ny))
        return (i + 0.5) * self.cell, (j + 0.5) * self.cell

    # ------------------------------------------------------------------ updates

    def integrate_rays(self, origin_xy: np.ndarray, ends_xy: np.ndarray, hit: np.ndarray) -> None:
        """Cells along each ray from origin become freer; end cells of hits more occupied."""
        if len(ends_xy) == 0:
            return
        d = ends_xy - origin_xy
        length = np.hypot(d[:, 0], d[:, 1])
        n = int(np.ceil(length.max() / (self.cell * 0.5))) + 1
        t = np.linspace(0.0, 1.0, n, endpoint=False)[None, :, None]
        pts = origin_xy[None, None, :] + d[:, None, :] * t          # rays x samples x 2
        keep = (t[..., 0] * length[:, None]) < (length[:, None] - self.cell * 0.7)
        fi, fj = self.index(pts[keep])
        ok = self.inside(fi, fj)
        free = np.zeros_like(self.logodds, dtype=bool)
        free[fi[ok], fj[ok]] = True
        hi, hj = self.index(ends_xy[hit])
        okh = self.inside(hi, hj)
        occ = np.zeros_like(free)
        occ[hi[okh], hj[okh]] = True
        free &= ~occ
        self.logodds[free] += L_FREE
        self.logodds[occ] += L_OCC
        np.clip(self.logodds, L_MIN, L_MAX, out=self.logodds)
        self.version += 1

    def mark_occupied(self, xy: np.ndarray, weight: float = L_OCC) -> None:
        i, j = self.index(xy)
        ok = self.inside(i, j)
        np.add.at(self.logodds, (i[ok], j[ok]), weight)
        np.clip(self.logodds, L_MIN, L_MAX, out=self.logodds)
        self.version += 1

    def forget(self, factor: float = 0.5) -> None:
        """Weaken every occupied cell (not the known boundary): stale obstacles, such as a
        teammate that has moved on, stop blocking plans; real ones come back when seen."""
        inner = self.logodds[1:-1, 1:-1]
        np.multiply(inner, factor, out=inner, where=inner > 0)
        self.version += 1

    def merge_max(self, other: "OccupancyGrid") -> None:
        """Conservative fusion of another grid of the same shape (oracle sharing)."""
        self.logodds = np.where(np.abs(other.logodds) > np.abs(self.logodds), other.logodds, self.logodds)
        self.version += 1

    # ------------------------------------------------------------------ queries

    def occupied(self) -> np.ndarray:
        return self.logodds > OCCUPIED

    def known(self) -> np.ndarray:
        return np.abs(self.logodds) > KNOWN

    def free(self) -> np.ndarray:
        return self.logodds < -KNOWN

    def inflated(self, radius_m: float) -> np.ndarray:
        occ = self.occupied()
        r = int(np.ceil(radius_m / self.cell))
        if r <= 0:
            return occ
        yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
        disk = (xx ** 2 + yy ** 2) <= r * r + r
        return ndimage.binary_dilation(occ, structure=disk)

    def frontiers(self, min_cells: int) -> list[np.ndarray]:
        """Clusters of free cells next to unknown cells, as arrays of (i, j)."""
        free = self.free()
        unknown = ~self.known()
        near_unknown = ndimage.binary_dilation(unknown, structure=np.ones((3, 3), bool))
        fr = free & near_unknown
        labels, n = ndimage.label(fr, structure=np.ones((3, 3), bool))
        if n == 0:
            return []
        idx = np.argwhere(labels > 0)
        lab = labels[idx[:, 0], idx[:, 1]]
        order = np.argsort(lab, kind="stable")
        idx, lab = idx[order], lab[order]
        splits = np.flatnonzero(np.diff(lab)) + 1
        return [c for c in np.split(idx, splits) if len(c) >= min_cells]

    def explored_fraction(self) -> float:
        return float(self.known().mean())
