from testbed.scene.objects import ObjectTable
from testbed.types import Entity, Status


def test_detections_associate_within_gate_and_fuse():
    t = ObjectTable(owner=1, gate_m=1.0)
    e, new = t.observe("red", (1.0, 1.0, 0.1), 0.1, 0.0)
    assert new and e.id == (1 << 16)
    e2, new2 = t.observe("red", (1.2, 1.0, 0.1), 0.1, 1.0)
    assert not new2 and e2 is e and 1.0 < e.x < 1.2
    _, new3 = t.observe("blue", (1.2, 1.0, 0.1), 0.1, 1.0)
    assert new3


def test_status_is_monotone_and_claims_tie_break():
    t = ObjectTable(owner=0, gate_m=1.0)
    e, _ = t.observe("red", (0, 0, 0), 0.1, 0.0)
    assert t.set_status(e, Status.CARRIED, 2, 5.0)
    assert not t.set_status(e, Status.CLAIMED, 1, 6.0)
    assert e.status == Status.CARRIED
    f, _ = t.observe("blue", (5, 5, 0), 0.1, 0.0)
    t.set_status(f, Status.CLAIMED, 3, 2.0)
    t.set_status(f, Status.CLAIMED, 1, 2.0)     # same time: lower id wins
    assert f.claimer == 1
    t.set_status(f, Status.CLAIMED, 0, 3.0)     # later claim loses
    assert f.claimer == 1


def test_released_claim_returns_to_pool_without_going_back():
    t = ObjectTable(owner=0, gate_m=1.0)
    e, _ = t.observe("red", (0, 0, 0), 0.1, 0.0)
    t.set_status(e, Status.CLAIMED, 4, 1.0)
    assert e.id not in t.open_targets()
    t.release(e, 9.0)
    assert e.status == Status.CLAIMED and e.id in t.open_targets()


def test_merge_received_duplicate_keeps_lower_id():
    t = ObjectTable(owner=5, gate_m=1.0)
    mine, _ = t.observe("red", (2.0, 2.0, 0.1), 0.1, 0.0)
    theirs = Entity(id=3, label="red", x=2.3, y=2.0, z=0.1, theta=0.0, sigma=0.1)
    t.merge(theirs)
    assert list(t.entities) == [3] and t.get(mine_id := (5 << 16)) is t.entities[3]
    assert mine_id not in t.entities


def test_a_lost_load_is_found_again_on_the_floor():
    t = ObjectTable(owner=0, gate_m=1.0)
    load = t.merge(Entity(3 << 16, "green", 5.9, 14.2, 0.1, 0.0, 0.1, Status.CARRIED, 3, 10.0))
    seen, new = t.observe("green", (5.9, 9.5, 0.1), 0.1, 20.0)   # the box its holder dropped
    assert new                                                   # a carried load is elsewhere
    t.set_status(seen, Status.CLAIMED, 2, 21.0)
    t.release(load, 50.0)                    # the holder went silent: the load lapses ...
    load.x, load.y = 5.6, 9.4                # ... to where the holder was last heard of
    kept = t.absorb_twin(load)
    assert kept is seen and len(t.entities) == 1 and t.get(load.id) is seen
    assert (kept.x, kept.y) == (5.9, 9.5) and kept.status == Status.CARRIED and kept.claimer == 2
    again, new = t.observe("green", (5.8, 9.6, 0.1), 0.1, 60.0)  # an unheld load is on the floor
    assert again is kept and not new


def test_a_lost_load_is_absorbed_within_the_gate_plus_slack():
    for slack, absorbed in ((0.0, False), (1.0, True)):
        t = ObjectTable(owner=0, gate_m=1.0)
        seen, _ = t.observe("green", (5.9, 10.0, 0.1), 0.1, 20.0)
        load = t.merge(Entity(3 << 16, "green", 5.4, 9.0, 0.1, 0.0, 0.1, Status.CARRIED, -1, 50.0))
        assert (t.absorb_twin(load, slack_m=slack) is seen) == absorbed   # 1.1 m apart


def test_two_reports_that_converge_within_the_gate_become_one():
    # One box reported from two drifted frames 1.06 m apart: two entities (gate 1.0) ...
    t = ObjectTable(owner=2, gate_m=1.0)
    mine, _ = t.observe("red", (5.01, 18.63, 0.1), 0.1, 0.0)
    theirs = t.merge(Entity(1, "red", 4.11, 19.19, 0.1, 0.0, 0.1, Status.CLAIMED, 3, 1.0))
    assert len(t.entities) == 2
    # ... until my next sighting, in a frame re-aligned since, brings mine within the gate
    kept, new = t.observe("red", (4.6, 18.8, 0.1), 0.05, 2.0)
    assert not new and kept is theirs and list(t.entities) == [1]
    assert t.get(mine.id) is theirs and kept.status == Status.CLAIMED and kept.claimer == 3
    assert 4.11 < kept.x < 5.01


def test_a_load_is_not_folded_into_another_box():
    t = ObjectTable(owner=0, gate_m=1.0)
    t.merge(Entity(3 << 16, "green", 5.0, 5.0, 0.1, 0.0, 0.1, Status.CARRIED, 3, 10.0))
    far, _ = t.observe("green", (6.2, 5.0, 0.1), 0.1, 11.0)
    t.observe("green", (5.9, 5.0, 0.1), 0.1, 12.0)            # fused towards the load
    assert len(t.entities) == 2 and t.entities[3 << 16].status == Status.CARRIED


def _report(robot, track, x, sigma):
    return Entity((robot << 16) | track, "red", x, 5.0, 0.1, 0.0, sigma)


def test_reports_from_unsure_frames_associate_over_a_wider_gate():
    unsure = ObjectTable(0, 1.0, gate_sigmas=2.0, gate_max_m=2.0)
    unsure.observe("red", (5.0, 5.0, 0.1), 0.6, 0.0)              # mine, my pose +-0.6 m
    kept = unsure.merge(_report(1, 0, 6.5, 0.6))                   # 1.5 m off, its pose +-0.6 m
    assert len(unsure.entities) == 1 and kept.id == 0              # 2 x 0.85 m > 1.5 m: one box
    sure = ObjectTable(0, 1.0, gate_sigmas=2.0, gate_max_m=2.0)
    sure.observe("red", (5.0, 5.0, 0.1), 0.05, 0.0)
    sure.merge(_report(1, 0, 6.5, 0.05))                           # confident frames: two boxes
    assert len(sure.entities) == 2
    capped = ObjectTable(0, 1.0, gate_sigmas=2.0, gate_max_m=2.0)
    capped.observe("red", (5.0, 5.0, 0.1), 3.0, 0.0)
    capped.merge(_report(1, 0, 7.5, 3.0))                          # never wider than gate_max_m
    assert len(capped.entities) == 2


def test_one_robot_s_own_entities_keep_the_fixed_gate():
    t = ObjectTable(0, 1.0, gate_sigmas=2.0, gate_max_m=2.0)
    t.observe("red", (5.0, 5.0, 0.1), 0.8, 0.0)
    t.observe("red", (6.5, 5.0, 0.1), 0.8, 1.0)                    # one frame: its offset is shared
    assert len(t.entities) == 2
    t.merge(_report(1, 0, 5.2, 0.05))                             # a teammate's report of the first
    assert len(t.entities) == 2


def test_copies_from_frames_that_drifted_apart_since_they_arrived_are_folded():
    import numpy as np

    t = ObjectTable(0, 1.0, gate_sigmas=2.0, gate_max_m=2.0)
    t.observe("red", (5.0, 5.0, 0.1), 0.05, 0.0)                   # mine
    t.merge(_report(1, 0, 6.4, 0.1))                               # 1.4 m off, frames agreed then
    assert len(t.entities) == 2
    t.frame_cov = {0: np.diag([0.09, 0.01]), 1: np.diag([0.16, 0.04])}
    assert abs(t.spread_now(0, 1) - 0.5) < 1e-12 and t.spread_now(0, 2) == 0.0
    t.coalesce_all()                                               # 2 x 0.5 m < 1.4 m: still two
    assert len(t.entities) == 2
    t.frame_cov = {0: np.diag([0.25, 0.01]), 1: np.diag([0.25, 0.04])}
    t.coalesce_all()                                               # 2 x 0.71 m > 1.4 m: one box
    assert len(t.entities) == 1 and t.get((1 << 16) | 0).id == 0
    t.observe("red", (8.0, 5.0, 0.1), 0.05, 1.0)                   # my own two: the fixed gate
    t.coalesce_all()
    assert len(t.entities) == 2


def test_frame_spread_is_both_pose_errors_along_the_worst_direction():
    import numpy as np

    from testbed.scene.fusion import frame_spread

    assert frame_spread(np.zeros((3, 3)), np.zeros((3, 3))) == 0.0
    a, b = np.diag([0.09, 0.01, 0.0]), np.diag([0.16, 0.04, 0.0])
    assert abs(frame_spread(a, b) - 0.5) < 1e-12          # sqrt(0.09 + 0.16)


def test_my_own_sighting_outweighs_a_report_from_an_unsure_frame():
    t = ObjectTable(0, 1.0, gate_sigmas=2.0, gate_max_m=2.0)
    mine, _ = t.observe("red", (5.0, 5.0, 0.1), 0.07, 0.0)
    t.merge(_report(1, 0, 6.4, 1.0))                      # 1.4 m off, frames +-1 m apart
    assert len(t.entities) == 1 and abs(t.get(mine.id).x - 5.0) < 0.01


def test_an_agent_regates_its_objects_from_its_own_and_its_teammates_spread_when_it_replans():
    import numpy as np

    from testbed import config
    from testbed.agent import Agent, Knowledge, Teammate
    from testbed.coordination.grid import OccupancyGrid
    from testbed.perception.mapping import ColumnRays
    from testbed.sensors.camera_model import Intrinsics

    cfg = config.load("small")
    objs = ObjectTable(0, 1.0, gate_sigmas=2.0, gate_max_m=3.0)
    objs.observe("red", (5.0, 5.0, 0.1), 0.05, 0.0)
    objs.merge(_report(1, 0, 6.4, 0.1))                            # 1.4 m off: two entities
    know = Knowledge(OccupancyGrid(cfg.world.size, cfg.coordination.grid_cell_m), objs,
                     {1: Teammate((1.0, 1.0), 0.0, cov=np.diag([0.25, 0.04]))})
    a = Agent(0, cfg, know, ColumnRays(Intrinsics.from_fov(64, 48, 80.0), 0.0, 0.4, max_range=8.0),
              depot=cfg.world.depot)
    a.pose, a.cov = (1.0, 1.0, 0.0), np.diag([0.25, 0.01, 0.001])
    a.decide(0.0)
    assert len(objs.entities) == 1 and objs.spread_now(0, 1) > 0.7
