"""Pickup and delivery in PyBullet: a parked box is out of everybody's way."""
import pybullet as p

from testbed import config
from testbed.episode import Episode


def test_parked_box_collides_with_nothing():
    ep = Episode(config.load("small", overrides=["perception.mode=ideal"], mode="oracle", robots=1, seed=0,
                             max_steps=1))
    c, rb, tid = ep.world.client, ep.robots[0], ep.world.target_ids[0]
    x, y, _ = rb.true_pose()
    p.resetBasePositionAndOrientation(tid, [x + 0.3, y, 0.13], [0, 0, 0, 1], physicsClientId=c)
    k = ep.carry.try_pickup(0, ep.world.target_labels[0], reach=1.0)
    assert k == 0
    x0, y0, x1, y1 = ep.world.layout.depot
    p.resetBasePositionAndOrientation(rb.body, [(x0 + x1) / 2, (y0 + y1) / 2, 0.08], [0, 0, 0, 1], physicsClientId=c)
    assert ep.carry.deliver(0) == 0
    box, _ = p.getBasePositionAndOrientation(tid, physicsClientId=c)
    # drive the robot over the parked box: no contact, it stays where it was put
    p.resetBasePositionAndOrientation(rb.body, [box[0], box[1], 0.08], [0, 0, 0, 1], physicsClientId=c)
    for _ in range(30):
        p.stepSimulation(physicsClientId=c)
    assert p.getContactPoints(bodyA=rb.body, bodyB=tid, physicsClientId=c) == ()
    assert p.getBasePositionAndOrientation(tid, physicsClientId=c)[0] == box
