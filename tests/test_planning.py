import numpy as np

from testbed.coordination import allocation, planner
from testbed.coordination.grid import OccupancyGrid


def walled_grid():
    g = OccupancyGrid((10.0, 6.0), 0.2)
    g.logodds[:] = -1.0                      # all known free
    g.logodds[0, :] = g.logodds[-1, :] = 3.0
    g.logodds[:, 0] = g.logodds[:, -1] = 3.0
    g.logodds[25, 0:22] = 3.0                # a wall at x = 5 m with a gap above y = 4.4 m
    return g


def test_path_goes_around_the_wall():
    g = walled_grid()
    cm = planner.plan_from(g, (2.0, 1.0), planner.cell_costs(g, 0.3))
    path = cm.path_to((40, 5))
    assert path is not None
    assert path[:, 1].max() > 4.4            # it had to use the gap
    occupied = g.inflated(0.0)
    i, j = g.index(path)
    assert not occupied[i, j].any()


def test_unreachable_goal():
    g = walled_grid()
    g.logodds[25, :] = 3.0                   # close the gap
    cm = planner.plan_from(g, (2.0, 1.0), planner.cell_costs(g, 0.3))
    assert cm.path_to((40, 5)) is None


def test_frontiers_border_unknown_space():
    g = OccupancyGrid((10.0, 6.0), 0.2)
    g.logodds[5:20, 5:20] = -1.0
    fr = g.frontiers(min_cells=3)
    assert len(fr) == 1
    cells = fr[0]
    assert cells[:, 0].min() == 5 and cells[:, 0].max() == 19


def test_rays_free_and_hit():
    g = OccupancyGrid((10.0, 6.0), 0.2)
    g.integrate_rays(np.array([1.0, 3.0]), np.array([[6.0, 3.0]]), np.array([True]))
    i, j = g.index(np.array([[3.0, 3.0], [6.0, 3.0]]))
    assert g.logodds[i[0], j[0]] < 0 < g.logodds[i[1], j[1]]


def test_allocation_lowest_cost_claims_and_busy_penalty():
    robots = [allocation.Candidate(0, (0.0, 0.0), False), allocation.Candidate(1, (5.0, 0.0), False)]
    targets = {7: (4.0, 0.0), 8: (1.0, 0.0)}
    assert allocation.my_assignment(0, robots, targets, 1.0, 5.0) == 8
    assert allocation.my_assignment(1, robots, targets, 1.0, 5.0) == 7
    robots[1].busy = True
    # robot 1 is 1 m from target 7 but busy: 1 + 5 > 4, so robot 0 gets the nearer target first
    assert allocation.my_assignment(0, robots, {7: (4.0, 0.0)}, 1.0, 5.0) == 7
