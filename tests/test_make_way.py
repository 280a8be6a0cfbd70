"""An idle robot next to a busy teammate drives out of its way; far from one, it stays."""
import math

import numpy as np

from testbed import config
from testbed.agent import CLEAR_OF_BUSY_M, Agent, Knowledge, Teammate
from testbed.coordination.grid import OccupancyGrid
from testbed.scene.objects import ObjectTable


def idle_agent(mate_xy, busy=True):
    cfg = config.load("small")
    grid = OccupancyGrid(cfg.world.size, cfg.coordination.grid_cell_m)
    grid.logodds[1:-1, 1:-1] = -2.0                       # all known free
    know = Knowledge(grid, ObjectTable(0, 1.0), {1: Teammate(mate_xy, 0.0, busy, None, heard=0.0)})
    a = Agent(0, cfg, know, rays=None, depot=cfg.world.depot)
    a.pose = (6.0, 4.0, 0.0)
    a.decide(1.0)          # nothing to claim, no frontier: idle
    return a


def test_an_idle_robot_makes_way_for_a_busy_teammate():
    a = idle_agent((7.0, 4.0))
    assert a.state == "idle" and a.path is not None and "make-way" in a.events
    end = a.path[-1]
    assert math.dist(end, (7.0, 4.0)) >= CLEAR_OF_BUSY_M - 0.2


def test_an_idle_robot_stays_when_nobody_busy_is_near():
    for mate, busy in (((7.0, 4.0), False), ((11.0, 7.0), True)):
        a = idle_agent(mate, busy)
        assert a.state == "idle" and a.path is None
