"""Stuck recovery: the rule of way between two robots head-on in an aisle, and the stuck
spell the metrics measure."""
import math

import numpy as np

from testbed import config
from testbed.agent import YIELD_BLOCK_M, Agent, Knowledge
from testbed.coordination.grid import OccupancyGrid
from testbed.scene.objects import ObjectTable
from testbed.scene.teammates import Teammate
from testbed.scoring.stuck import StuckSpells
from testbed.types import Entity, Status


def agent(rid, pose, mate_id, mate_xy, mate_busy, state="explore"):
    cfg = config.load("small")
    grid = OccupancyGrid(cfg.world.size, cfg.coordination.grid_cell_m)
    grid.logodds[1:-1, 1:-1] = -2.0                       # all known free
    know = Knowledge(grid, ObjectTable(rid, 1.0), {mate_id: Teammate(mate_xy, 0.0, mate_busy, None, heard=0.0)})
    a = Agent(rid, cfg, know, rays=None, depot=cfg.world.depot)
    a.pose, a.state, a.last_t = pose, state, 0.0
    a.path = np.array([[pose[0], pose[1]], [pose[0] + 4 * math.cos(pose[2]), pose[1] + 4 * math.sin(pose[2])]])
    return a


def head_on(busy0, busy1):
    """Robots 0 and 1 facing each other 0.6 m apart, each knowing the other's state."""
    a0 = agent(0, (5.0, 4.0, 0.0), 1, (5.6, 4.0), busy1, "carry" if busy0 else "explore")
    a1 = agent(1, (5.6, 4.0, math.pi), 0, (5.0, 4.0), busy0, "carry" if busy1 else "explore")
    return a0, a1


def test_exactly_one_of_two_robots_has_the_way():
    for busy0 in (False, True):
        for busy1 in (False, True):
            a0, a1 = head_on(busy0, busy1)
            assert a0._has_way(1) != a1._has_way(0)
            if busy0 != busy1:   # a robot with a task goes first
                assert a0._has_way(1) == busy0


def drive(a, t0, t1, dt=0.1):
    """Run a's control from t0 to t1 standing still (the teammate does not move either)."""
    out, t = [], t0
    while t < t1:
        out.append(a._command(t, dt))
        t += dt
    return out


def test_a_standoff_is_resolved_within_seconds_by_the_rule_of_way():
    # robot 1 carries, robot 0 explores: robot 0 gives way, robot 1 waits for it
    a0, a1 = head_on(False, True)
    drive(a0, 0.0, 4.0)
    drive(a1, 0.0, 4.0)
    assert "yield" in a0.events and "stuck" in a0.events
    assert "wait" in a1.events and "yield" not in a1.events
    # the yielder backs off now and plans around a disk at the blocker that closes the aisle
    assert a0._command(4.0, 0.1)[0] < 0
    (bx, by, r, until), = a0.blocks
    assert (bx, by) == (5.6, 4.0) and r == YIELD_BLOCK_M and until > 4.0
    assert a1._command(4.0, 0.1)[0] >= 0 and not a1.blocks   # it keeps its path, no backing off


def test_the_robot_with_the_way_gives_way_too_if_the_jam_persists():
    a0, a1 = head_on(False, True)
    drive(a1, 0.0, 4.0)            # it waited once for robot 0
    a1.events.clear()
    a1.path = np.array([[5.6, 4.0], [1.6, 4.0]])
    drive(a1, 4.0, 12.0)           # robot 0 never left
    assert "yield" in a1.events and a1.blocks


def corridor_agent():
    """Robot 0, busy, in a 1.8 m corridor along y = 4 (walls at y 3.1 and 4.9 from x 3 to
    11, closed at x 11), heading east towards robot 1 at (7.6, 4)."""
    a0, _ = head_on(True, True)
    a0.pose = (7.0, 4.0, 0.0)
    a0.know.teammates[1].xy = (7.6, 4.0)
    cx, cy = a0.know.grid.centres_xy
    wall = ((np.abs(cy - 3.0) < 0.1) | (np.abs(cy - 5.0) < 0.1)) & (cx > 3.0) & (cx < 11.0)
    wall |= (np.abs(cx - 11.0) < 0.1) & (cy > 3.0) & (cy < 5.0)
    a0.know.grid.logodds[wall] = 5.0
    return a0


def test_a_yielder_with_no_way_round_waits_aside_and_a_disk_closing_everything_is_dropped():
    a0 = corridor_agent()
    a0.blocks = [(7.6, 4.0, YIELD_BLOCK_M, 30.0)]   # yielding to robot 1
    a0.state = "fetch"                      # its target lies beyond the blocker, at the corridor's end
    e = a0.know.objects.merge(Entity(5, "red", 10.4, 4.0, 0.1, 0.0, 0.05, Status.CLAIMED, 0, 1.0))
    a0.target = e.id
    a0._plan(1.0)
    assert "make-way" in a0.events and a0.path is not None
    end = a0.path[-1]
    assert math.dist(end, (7.6, 4.0)) >= 2.0 - 0.2 and end[0] < 7.0   # back down the corridor
    a0.blocks = [(7.6, 4.0, 50.0, 30.0)]   # a disk over the whole world, no place aside: dropped,
    a0.events.clear()                       # the plan is the one without it (the teammate's own
    a0._plan(2.0)                           # disk still fills the corridor: unreachable for now)
    assert not a0.blocks and "make-way" not in a0.events and f"unreachable:{e.id}" in a0.events


def test_stuck_spells_count_steps_with_a_goal_and_no_net_motion():
    s = StuckSpells(2)
    for step in range(30):
        s.update(0, step, (1.0 + 0.01 * (step % 3), 2.0), True)    # jitters in place
        s.update(1, step, (1.0 + 0.6 * step, 2.0), True)            # drives on
    assert s.longest == [29, 0]
    s.update(0, 30, (1.0, 2.0), False)                              # idle: no goal, no spell
    s.update(0, 31, (1.0, 2.0), True)
    assert s.current[0] == 0 and s.metrics()["longest_stuck_spell_steps"] == 29


def test_a_yielder_waits_aside_rather_than_take_a_long_way_round():
    a0 = corridor_agent()
    cx, cy = a0.know.grid.centres_xy
    a0.know.grid.logodds[(np.abs(cx - 11.0) < 0.1) & (cy > 3.1) & (cy < 4.9)] = -2.0   # open the east end
    a0.blocks = [(7.6, 4.0, YIELD_BLOCK_M, 30.0)]
    a0.state = "fetch"
    e = a0.know.objects.merge(Entity(5, "red", 10.4, 4.0, 0.1, 0.0, 0.05, Status.CLAIMED, 0, 1.0))
    a0.target = e.id
    a0._plan(1.0)   # round the corridor's walls is over 10 m further than through it
    assert "make-way" in a0.events and a0.path[-1][0] < 7.0
    a0.know.grid.logodds[1:-1, 1:-1] = -2.0   # no corridor: round the disk is a short way
    a0.blocks, a0.events = [(7.6, 4.0, YIELD_BLOCK_M, 30.0)], []
    a0._plan(2.0)
    assert "make-way" not in a0.events and a0.path is not None and a0.path[-1][0] > 9.5
    away = [p for p in a0.path if math.dist(p, a0.pose[:2]) > 0.5]   # the start lies in the disk
    assert min(math.dist(p, (7.6, 4.0)) for p in away) > YIELD_BLOCK_M - 0.25   # round it


def test_two_lost_loads_of_one_silent_holder_fold_into_one_without_error():
    # teammate 1 went silent holding what its teammates know as two boxes of one colour side by
    # side (one box reported twice): the first lapse folds the second into it, and the loop
    # over the table must not come back to the entry that left it
    a = agent(0, (2.0, 2.0, 0.0), 1, (6.0, 4.0), True)
    objs = a.know.objects
    for eid, x in ((1 << 16 | 1, 6.0), (1 << 16 | 2, 6.3)):
        objs.entities[eid] = Entity(eid, "red", x, 4.0, 0.1, 0.0, 0.1, Status.CARRIED, 1, 0.0)
    a._lapse_claims(a.co.claim_timeout_s + 1.0)
    assert list(objs.entities) == [1 << 16 | 1]
    a._lapse_claims(a.co.claim_timeout_s + 2.0)   # the claim it took from its twin lapses too
    assert objs.entities[1 << 16 | 1].claimer == -1
