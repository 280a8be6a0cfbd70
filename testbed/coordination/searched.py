"""Where teammates have looked: the cells inside the camera views that their message
headers imply, for exploration only (never for the occupancy grid).

A semantic receiver learns free space only along the rays to the edge cells it receives,
so its frontiers stay open over floor a teammate has already searched, and the team
searched the same aisles twice while a far corner waited: the last target of the warehouse
(6 robots, seed 0) was found at step 197 against 119 for a team sharing one map. Every
header carries its sender's pose; a teammate facing a place within `range_m` would have
reported a target there (event E1), so a frontier there is worth less. Each view is cast
as rays over the camera's horizontal field of view that stop at the first cell the
receiver holds as occupied, so a known wall ends the view; one the receiver has not seen
does not, which is why this only lowers a frontier's priority and never closes it."""
from __future__ import annotations

import math

import numpy as np

from testbed.coordination.grid import OCCUPIED, OccupancyGrid

RAYS = 24


class SearchedLayer:
    def __init__(self, grid: OccupancyGrid, hfov_rad: float, range_m: float):
        self.cells = np.zeros((grid.nx, grid.ny), bool)
        self.half_fov, self.range_m = hfov_rad / 2, range_m
        steps = np.arange(0.5, range_m / grid.cell) * grid.cell            # along each ray
        bearings = np.linspace(-self.half_fov, self.half_fov, RAYS)
        # (RAYS, S) offsets in the viewer's frame
        self._fwd = np.cos(bearings)[:, None] * steps[None]
        self._left = np.sin(bearings)[:, None] * steps[None]

    def mark_view(self, grid: OccupancyGrid, x: float, y: float, heading: float) -> None:
        """A teammate at (x, y) facing `heading` (both in my frame) looked over its view."""
        if self.range_m <= 0:
            return
        c, s = math.cos(heading), math.sin(heading)
        i, j = grid.index(np.stack([x + c * self._fwd - s * self._left,
                                    y + s * self._fwd + c * self._left], axis=-1))
        inside = grid.inside(i, j)
        i, j = np.clip(i, 0, grid.nx - 1), np.clip(j, 0, grid.ny - 1)
        blocked = (grid.logodds[i, j] > OCCUPIED) | ~inside   # the view's cells only, not the grid
        # each ray reaches up to (not into) its first blocked cell
        reach = np.where(blocked.any(axis=1), blocked.argmax(axis=1), blocked.shape[1])
        seen = np.arange(blocked.shape[1])[None] < reach[:, None]
        self.cells[i[seen], j[seen]] = True

    def fraction(self, cells: np.ndarray) -> float:
        """Share of the (N, 2) cells that a teammate has looked at."""
        return float(self.cells[cells[:, 0], cells[:, 1]].mean()) if len(cells) else 0.0
