"""A status change that says the entity is absent takes it out of the receiver's pool."""
from types import SimpleNamespace

import numpy as np

from testbed.comms.codec import decode, encode
from testbed.comms.messages import Header, StatusChange
from testbed.scene.fusion import Fusion
from testbed.scene.objects import ObjectTable
from testbed.types import Status


class Talker:
    def heard(self, entities):
        pass


def receiver():
    know = SimpleNamespace(objects=ObjectTable(owner=1, gate_m=1.5), teammates={}, scene=None)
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
