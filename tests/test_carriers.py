"""A box riding on a teammate is matched to its load: never a new entity or a target to fetch.
Its carrier's position comes with every header, its load with the pickup's status message and
with every heartbeat."""
from types import SimpleNamespace

import numpy as np

from testbed.comms.codec import decode, encode
from testbed.comms.messages import Header, Heartbeat, StatusChange
from testbed.scene.carriers import carried_load
from testbed.scene.fusion import Fusion
from testbed.scene.objects import ObjectTable
from testbed.types import Status

SPEED = 1.0


class Talker:
    def heard(self, entities):
        pass


def receiver():
    """Robot 1's fusion; robot 0 is the carrier."""
    know = SimpleNamespace(objects=ObjectTable(owner=1, gate_m=1.5), teammates={}, scene=None, searched=None)
    return Fusion(SimpleNamespace(know=know, id=1), Talker())


def header(t, x, y):
    return Header(0, int(t), t, x, y, 0.0, np.eye(3) * 0.01)


def test_a_box_on_a_carrier_heard_of_by_status_is_its_load():
    f = receiver()
    know = f.agent.know
    # robot 0 picked up entity 7 at (2, 3) and drove on; its status and a later heartbeat arrive
    f.apply(0, decode(encode(StatusChange(header(10.0, 2.0, 3.0), 7, Status.CARRIED, 0, 10.0, 2.0, 3.0, 0.1,
                                          "red"))), 10.0)
    f.apply(0, decode(encode(Heartbeat(header(20.0, 8.0, 3.0), True, 7, None))), 20.0)
    assert carried_load(know, 1, "red", (8.5, 3.2, 0.1), 20.0, SPEED) == 7     # seen on the carrier
    assert carried_load(know, 1, "blue", (8.5, 3.2, 0.1), 20.0, SPEED) is None  # another colour
    assert carried_load(know, 1, "red", (11.0, 3.0, 0.1), 20.0, SPEED) is None  # 3 m from it
    # a header 2 s old: the carrier may be up to 2 m further on
    assert carried_load(know, 1, "red", (10.5, 3.0, 0.1), 22.0, SPEED) == 7
    # a box on the floor that I know of next to the carrier is that box
    know.objects.observe("red", (9.0, 3.0, 0.1), 0.05, 20.0)
    assert carried_load(know, 1, "red", (9.0, 3.1, 0.1), 20.0, SPEED) is None


def test_the_heartbeat_alone_tells_a_carrier_when_the_status_message_was_lost():
    f = receiver()
    know = f.agent.know
    f.apply(0, decode(encode(StatusChange(header(5.0, 2.0, 3.0), 7, Status.CLAIMED, 0, 5.0, 2.0, 3.0, 0.1,
                                          "red"))), 5.0)
    hb = decode(encode(Heartbeat(header(20.0, 8.0, 3.0), True, 7, None, carrying=True)))
    assert hb.carrying
    f.apply(0, hb, 20.0)
    assert know.teammates[0].carrying and know.teammates[0].target == 7
    assert carried_load(know, 1, "red", (8.4, 3.0, 0.1), 20.0, SPEED) == 7
    f.apply(0, decode(encode(Heartbeat(header(21.0, 8.0, 3.0), True, 7, None))), 21.0)   # fetching it
    assert carried_load(know, 1, "red", (8.4, 3.0, 0.1), 21.0, SPEED) is None


def test_a_load_seen_by_the_camera_makes_no_entity():
    """Robot 1's frame pipeline drops a detection of robot 0's load before its table sees it."""
    from testbed.perception.detection import Detection
    from testbed.pipeline import FramePipeline
    from testbed.sensing import Seen

    f = receiver()
    f.apply(0, decode(encode(StatusChange(header(10.0, 2.0, 3.0), 7, Status.CARRIED, 0, 10.0, 2.0, 3.0, 0.1,
                                          "red"))), 10.0)
    f.apply(0, decode(encode(Heartbeat(header(20.0, 8.0, 3.0), True, 7, None, carrying=True))), 20.0)
    load = Detection("red", np.array([8.3, 3.1, 0.1]), 0.05, 30)
    free = Detection("red", np.array([4.0, 6.0, 0.1]), 0.05, 30)

    class Sensing:
        def camera(self, image, eye, agent):
            return Seen((7.0, 3.0, 0.0), np.zeros((3, 3)), None, None, [load, free], None, None)

    class Camera:
        def render(self, eye, R, t):
            return None

    robot = SimpleNamespace(camera_eye=lambda: (np.zeros(3), np.eye(3)))
    cfg = SimpleNamespace(robot=SimpleNamespace(max_speed=SPEED))
    prof = SimpleNamespace(stage=lambda name: __import__("contextlib").nullcontext())
    frame = FramePipeline(robot, Camera(), Sensing(), cfg, prof).observe(20.0, f.agent)
    assert frame.seen.detections == [free]
