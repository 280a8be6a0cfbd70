"""Teammates' views as searched cells: the wedge of a header's pose, cut by known walls,
and frontier choice preferring places nobody has looked at."""
import math

import numpy as np

from testbed.coordination.explore import choose_frontier
from testbed.coordination.grid import L_MAX, OccupancyGrid
from testbed.coordination.planner import cell_costs, plan_from
from testbed.coordination.searched import SearchedLayer


def test_a_view_covers_its_wedge_up_to_range_and_stops_at_a_known_wall():
    grid = OccupancyGrid((12.0, 8.0), 0.2)
    grid.logodds[35:37, :] = L_MAX                           # a wall at x = 7.0-7.4
    layer = SearchedLayer(grid, hfov_rad=math.radians(90), range_m=4.0)
    layer.mark_view(grid, 5.0, 4.0, 0.0)                     # facing the wall, 2 m away
    i, j = np.nonzero(layer.cells)
    x, y = (i + 0.5) * 0.2, (j + 0.5) * 0.2
    assert layer.cells[grid.index(np.array([6.5, 4.0]))]     # in front, short of the wall
    assert not layer.cells[grid.index(np.array([7.7, 4.0]))]  # behind it
    assert x.max() < 7.0 and x.min() >= 5.0
    assert np.all(np.abs(np.arctan2(y - 4.0, x - 5.0)) <= math.radians(45) + 0.1)
    layer.mark_view(grid, 5.0, 4.0, math.pi / 2)             # facing up: nothing in the way
    assert layer.cells[grid.index(np.array([5.0, 7.5]))] and not layer.cells[grid.index(np.array([3.0, 4.0]))]


def test_exploration_prefers_the_frontier_nobody_has_looked_at():
    grid = OccupancyGrid((12.0, 8.0), 0.2)
    grid.logodds[10:50, 16:24] = -2.0                        # a corridor x 2-10, y 3.2-4.8 ...
    grid.logodds[10:50, [15, 24]] = L_MAX                    # ... walled along both sides
    cm = plan_from(grid, (5.0, 4.0), cell_costs(grid, 0.2))
    plain = choose_frontier(grid, cm, 4, [], 4.0, [])
    assert plain[0] < 3.0                                    # the nearer, west end
    layer = SearchedLayer(grid, hfov_rad=math.radians(90), range_m=4.0)
    layer.mark_view(grid, 5.0, 4.0, math.pi)                 # a teammate looked west
    other = choose_frontier(grid, cm, 4, [], 4.0, [], searched=layer, searched_penalty=10.0)
    assert other is not None and other[0] > 9.0              # so the east end comes first
    assert choose_frontier(grid, cm, 4, [], 4.0, [], searched=layer, searched_penalty=0.0) == plain
