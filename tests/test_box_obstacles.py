"""Boxes on the floor are left out of the map (targets must stay reachable), so planning
takes every known one but the robot's own target as an obstacle."""
import math

import numpy as np

from testbed import config
from testbed.agent import Agent, Knowledge
from testbed.coordination.grid import OccupancyGrid
from testbed.scene.objects import ObjectTable
from testbed.types import Status


def fetching_agent():
    cfg = config.load("small")
    grid = OccupancyGrid(cfg.world.size, cfg.coordination.grid_cell_m)
    grid.logodds[1:-1, 1:-1] = -2.0                       # all known free
    objs = ObjectTable(0, 1.0)
    target, _ = objs.observe("red", (8.0, 4.0, 0.1), 0.05, 0.0)
    other, _ = objs.observe("green", (6.0, 4.0, 0.1), 0.05, 0.0)   # on the straight line to it
    a = Agent(0, cfg, Knowledge(grid, objs, {}), rays=None, depot=cfg.world.depot)
    a.pose = (4.0, 4.0, 0.0)
    objs.set_status(target, Status.CLAIMED, 0, 1.0)
    a.state, a.target = "fetch", target.id
    return a, target, other


def test_a_path_goes_round_a_box_in_the_way_but_reaches_its_own():
    a, target, other = fetching_agent()
    a.decide(1.0)
    path = np.asarray(a.path)
    assert a.state == "fetch" and path is not None
    touch = a.cfg.robot.radius + a.cfg.world.targets.size / 2
    seg = np.linspace(path[:-1], path[1:], 20).reshape(-1, 2)   # the path, densely
    assert np.hypot(*(seg - (other.x, other.y)).T).min() >= touch - 0.05
    assert math.dist(path[-1], (target.x, target.y)) < a.cfg.robot.reach_m


def test_carried_and_gone_boxes_are_not_obstacles():
    for change in ("carried", "gone"):
        a, _, other = fetching_agent()
        if change == "carried":
            a.know.objects.set_status(other, Status.CARRIED, 1, 2.0)
        else:
            a.know.objects.gone.add(other.id)
        assert a._dynamic_cost(a.know.grid) is None
