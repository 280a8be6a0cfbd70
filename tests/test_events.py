"""Event triggers E1-E4 and the heartbeat."""
import math

import numpy as np
from hypothesis import given, settings
from hypothesis.extra import numpy as hnp

from testbed.comms.events import EventTrigger, edge_change
from testbed.comms.settings import CommsConfig
from testbed.types import Entity, Status

CFG = CommsConfig(heartbeat_s=5.0, delta_p_m=0.3, delta_theta_rad=0.3, delta_e=0.05)


def ent(i=1, x=0.0, y=0.0, theta=0.0, status=Status.UNASSIGNED, claimer=-1):
    return Entity(id=i, label="red", x=x, y=y, z=0.1, theta=theta, sigma=0.1, status=status, claimer=claimer)


def test_e1_new_target_until_sent():
    trig = EventTrigger(CFG)
    e = ent(1)
    assert trig.check(0.0, [e]) == {"E1"}
    assert trig.fired_ids["E1"] == {1}
    assert trig.check(1.0, [e]) == {"E1"}          # not sent yet: keeps firing
    trig.mark_sent(1.0, [e])
    assert trig.check(2.0, [e]) == set()
    assert trig.check(2.0, [e, ent(2)]) == {"E1"} and trig.changed() == {2}


def test_e2_moved_position_or_heading():
    trig = EventTrigger(CFG)
    trig.mark_sent(0.0, [ent(1, x=1.0, theta=3.0)])
    assert trig.check(1.0, [ent(1, x=1.29, theta=3.0)]) == set()
    assert trig.check(1.0, [ent(1, x=1.31, theta=3.0)]) == {"E2"}
    assert trig.check(1.0, [ent(1, x=1.0, theta=-3.0)]) == set()        # 0.28 rad across +-pi
    assert trig.check(1.0, [ent(1, x=1.0, theta=-2.9)]) == {"E2"}       # 0.38 rad
    assert trig.fired_ids["E2"] == {1}


def test_e3_status_and_claim_changes():
    trig = EventTrigger(CFG)
    trig.mark_sent(0.0, [ent(1)])
    assert trig.check(1.0, [ent(1, status=Status.CLAIMED, claimer=2)]) == {"E3"}
    trig.mark_sent(1.0, [ent(1, status=Status.CLAIMED, claimer=2)])
    assert trig.check(2.0, [ent(1, status=Status.CLAIMED, claimer=3)]) == {"E3"}
    both = trig.check(2.0, [ent(1, x=5.0, status=Status.CARRIED, claimer=2)])
    assert both == {"E2", "E3"}


def test_edge_change_definition():
    a = np.zeros((4, 4), bool)
    assert edge_change(a, a) == 0.0                      # both empty: no change, no division by 0
    assert edge_change(None, a) == 0.0                   # nothing to send
    b = a.copy()
    b[0, :] = True
    assert edge_change(None, b) == 1.0 and edge_change(a, b) == 1.0
    c = b.copy()
    c[1, 0] = True
    assert edge_change(b, c) == 1 / 5                    # 1 differing cell over a union of 5
    assert edge_change(np.zeros((2, 2), bool), b) == 1.0  # grid changed


@settings(max_examples=60, deadline=None)
@given(hnp.arrays(bool, (6, 7)), hnp.arrays(bool, (6, 7)))
def test_edge_change_is_a_bounded_symmetric_distance(a, b):
    d = edge_change(a, b)
    assert 0.0 <= d <= 1.0 and math.isclose(d, edge_change(b, a))
    assert (d == 0.0) == np.array_equal(a, b)


def test_e4_fires_above_delta_e_and_resets_on_send():
    trig = EventTrigger(CFG)
    mask = np.zeros((100, 100), bool)
    mask[10, :] = True                                   # 100 cells
    assert trig.check(0.0, [], mask) == {"E4"}
    trig.mark_sent(0.0, edge_mask=mask)
    small = mask.copy()
    small[20, :4] = True                                 # 4 / 104 < 0.05
    assert trig.check(1.0, [], small) == set()
    big = mask.copy()
    big[20, :10] = True                                  # 10 / 110 > 0.05
    assert trig.check(1.0, [], big) == {"E4"}
    mask[30, 0] = True                                   # caller's array changing later does not matter
    assert trig.check(1.0, [], small) == set()


def test_heartbeat_only_when_quiet():
    trig = EventTrigger(CFG)
    assert trig.check(0.0) == {"HB"}                     # never sent: announce
    trig.mark_sent(0.0)
    assert trig.check(4.9) == set()
    assert trig.check(5.0) == {"HB"}
    assert trig.check(5.0, [ent(1)]) == {"E1"}           # something else goes: no heartbeat
    trig.mark_sent(5.0, [ent(1)])
    assert trig.check(9.0, [ent(1)]) == set()
    assert trig.check(10.0, [ent(1)]) == {"HB"}
