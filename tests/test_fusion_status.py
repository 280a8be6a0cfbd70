"""Status changes and heartbeats at the receiver: an absent entity leaves the pool; claims are
soft state, refreshed and released by the holder's heartbeats."""
from types import SimpleNamespace

import numpy as np

from testbed.comms.codec import decode, encode
from testbed.comms.messages import Header, Heartbeat, StatusChange
from testbed.scene.fusion import Fusion
from testbed.scene.objects import ObjectTable
from testbed.types import Entity, Status


class Talker:
    def heard(self, entities):
        pass


def receiver():
    know = SimpleNamespace(objects=ObjectTable(owner=1, gate_m=1.5), teammates={}, scene=None, searched=None)
    return Fusion(SimpleNamespace(know=know), Talker())


def test_absent_status_removes_the_entity_from_the_pool():
    for absent in (False, True):
        f = receiver()
        h = Header(0, 1, 10.0, 0.0, 0.0, 0.0, np.eye(3) * 0.01)
        # the sender releases its claim on entity 7; with absent, it also found it missing
        msg = decode(encode(StatusChange(h, 7, Status.CLAIMED, -1, 10.0, 2.0, 3.0, 0.1, "red", absent)))
        assert msg.absent == absent
        f.apply(0, msg, 10.0)
        objs = f.agent.know.objects
        assert objs.get(7) is not None
        assert (7 in objs.open_targets()) != absent


def heartbeat(sender: int, t: float, target: int):
    return decode(encode(Heartbeat(Header(sender, int(t), t, 0.0, 0.0, 0.0, np.eye(3) * 0.01), True, target)))


def claimed_by(f, robot: int, t: float, eid: int = 7):
    objs = f.agent.know.objects
    e = objs.merge(Entity(eid, "red", 2.0, 3.0, 0.1, 0.0, 0.3, Status.UNASSIGNED, -1, 1.0))
    objs.set_status(e, Status.CLAIMED, robot, t)
    return e


def test_a_heartbeat_naming_another_target_releases_a_stale_claim():
    # robot 0 claimed 7 at t=10, then dropped it, and the release was lost
    f = receiver()
    e = claimed_by(f, 0, 10.0)
    f.apply(0, heartbeat(0, 20.0, -1), 20.0)
    assert e.claimer == -1 and 7 in f.agent.know.objects.open_targets()


def test_a_heartbeat_naming_the_target_keeps_the_claim_and_an_older_one_changes_nothing():
    f = receiver()
    e = claimed_by(f, 0, 10.0)
    f.apply(0, heartbeat(0, 20.0, 7), 20.0)
    assert e.claimer == 0
    f.apply(0, heartbeat(0, 5.0, -1), 21.0)   # sent before the claim, delivered late
    assert e.claimer == 0


def test_a_heartbeat_restores_a_lost_claim_but_not_over_another_robots():
    f = receiver()
    objs = f.agent.know.objects
    e = objs.merge(Entity(7, "red", 2.0, 3.0, 0.1, 0.0, 0.3, Status.UNASSIGNED, -1, 1.0))
    f.apply(0, heartbeat(0, 20.0, 7), 20.0)
    assert e.status == Status.CLAIMED and e.claimer == 0
    other = claimed_by(f, 2, 10.0, eid=9)
    f.apply(0, heartbeat(0, 21.0, 9), 21.0)
    assert other.claimer == 2


def test_a_heartbeat_naming_an_unknown_target_changes_nothing():
    f = receiver()
    e = claimed_by(f, 0, 10.0)
    f.apply(0, heartbeat(0, 20.0, 12345), 20.0)
    assert e.claimer == 0


def test_a_load_its_holder_no_longer_names_stays_carried():
    # the holder delivered it and the status was lost: nobody should go and fetch it again
    f = receiver()
    e = claimed_by(f, 0, 10.0)
    f.agent.know.objects.set_status(e, Status.CARRIED, 0, 12.0)
    f.apply(0, heartbeat(0, 20.0, -1), 20.0)
    assert e.status == Status.CARRIED and e.claimer == 0
    assert 7 not in f.agent.know.objects.open_targets()


def test_a_teammate_s_latest_header_covariance_is_kept():
    f = receiver()
    f.apply(0, heartbeat(0, 20.0, -1), 20.0)
    mate = f.agent.know.teammates[0]
    assert mate.cov.shape == (2, 2) and np.allclose(mate.cov, np.eye(2) * 0.01, atol=1e-4)
    late = decode(encode(Heartbeat(Header(0, 3, 30.0, 0.0, 0.0, 0.0, np.eye(3) * 0.25), True, -1)))
    early = decode(encode(Heartbeat(Header(0, 2, 25.0, 0.0, 0.0, 0.0, np.eye(3) * 4.0), True, -1)))
    f.apply(0, late, 30.0)
    f.apply(0, early, 31.0)                  # arrives late: older news does not replace it
    assert np.allclose(mate.cov, np.eye(2) * 0.25, atol=1e-3)


def test_two_claims_made_in_one_step_resolve_the_same_way_at_both_robots():
    """Robots 0 and 1 claim entity 7 at t=8, each sees it again before their claims cross
    (sent a step later): both end up agreeing that robot 0, the lower id, holds it."""
    from types import SimpleNamespace as NS

    from testbed.comms.talkers import status_message

    fusions = []
    for me in (0, 1):
        objs = ObjectTable(owner=me, gate_m=1.5)
        e = objs.merge(Entity(7, "red", 2.0, 3.0, 0.1, 0.0, 0.3, Status.UNASSIGNED, -1, 1.0))
        objs.set_status(e, Status.CLAIMED, me, 8.0)
        objs.observe("red", (2.0, 3.05, 0.1), 0.05, 8.5)        # a sighting does not move the claim
        know = NS(objects=objs, teammates={}, scene=None, searched=None)
        fusions.append(Fusion(NS(know=know, id=me, cov=np.eye(3) * 0.01, pose=(0.0, 0.0, 0.0),
                                 fix_shift=(0.0, 0.0), pose_cov=lambda: np.eye(3) * 0.01), Talker()))
    radio = NS(next_seq=lambda rid: 1)
    sent = [status_message(f.agent, radio, 7, 9.0) for f in fusions]
    assert all(m.stamp == 8.0 for m in sent)
    fusions[0].apply(1, decode(encode(sent[1])), 9.0)
    fusions[1].apply(0, decode(encode(sent[0])), 9.0)
    assert [f.agent.know.objects.get(7).claimer for f in fusions] == [0, 0]
