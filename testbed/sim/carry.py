"""Physical pickup and delivery of targets: a carried box rides on its robot by a fixed
constraint and is parked, static, in the depot when delivered."""
from __future__ import annotations

import math

import numpy as np
import pybullet as p

from testbed.robot.diffdrive import DiffDriveRobot
from testbed.sim.world import SimWorld

CARRIED_MASS_KG = 0.02


class Carry:
    """Physical pickup (a fixed constraint to the payload point) and delivery."""

    def __init__(self, world: SimWorld, robots: list[DiffDriveRobot], size: float):
        self.world, self.robots, self.size = world, robots, size
        n = len(world.target_ids)
        self.state = ["floor"] * n            # floor | carried | delivered
        self.by = [-1] * n
        self.constraint = [None] * n
        self.delivered_count = 0

    def on_floor(self) -> np.ndarray:
        return np.array([s == "floor" for s in self.state], bool)

    def try_pickup(self, r: int, label: str, reach: float) -> int | None:
        """The nearest floor target of this label within reach of robot r, attached."""
        rx, ry, _ = self.robots[r].true_pose()
        best, best_d = None, reach
        for k, tid in enumerate(self.world.target_ids):
            if self.state[k] != "floor" or self.world.target_labels[k] != label:
                continue
            tx, ty, _ = self.world.target_position(k)
            d = math.hypot(tx - rx, ty - ry)
            if d <= best_d:
                best, best_d = k, d
        if best is None:
            return None
        c = self.world.client
        robot = self.robots[r]
        tid = self.world.target_ids[best]
        # a payload on top collides with nothing and weighs little: its contacts and its load
        # on the rear caster would make the wheels slip (and the odometry with them)
        p.setCollisionFilterGroupMask(tid, -1, 0, 0, physicsClientId=c)
        p.changeDynamics(tid, -1, mass=CARRIED_MASS_KG, localInertiaDiagonal=[CARRIED_MASS_KG * self.size ** 2 / 6] * 3,
                         physicsClientId=c)
        local = [-0.05, 0.0, robot.spec.payload_z * robot.spec.scale + self.size / 2]
        pos, orn = p.getBasePositionAndOrientation(robot.body, physicsClientId=c)
        R = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        p.resetBasePositionAndOrientation(tid, (np.asarray(pos) + R @ local).tolist(), orn, physicsClientId=c)
        self.constraint[best] = p.createConstraint(robot.body, -1, tid, -1, p.JOINT_FIXED, [0, 0, 0],
                                                   parentFramePosition=local, childFramePosition=[0, 0, 0],
                                                   physicsClientId=c)
        p.changeConstraint(self.constraint[best], maxForce=500, physicsClientId=c)
        self.state[best], self.by[best] = "carried", r
        return best

    def carried_by(self, r: int) -> int | None:
        for k, s in enumerate(self.state):
            if s == "carried" and self.by[k] == r:
                return k
        return None

    def deliver(self, r: int) -> int | None:
        k = self.carried_by(r)
        rx, ry, _ = self.robots[r].true_pose()
        if k is None or not self.world.in_depot(rx, ry, margin=0.3):
            return None
        c = self.world.client
        p.removeConstraint(self.constraint[k], physicsClientId=c)
        x0, y0, x1, _ = self.world.layout.depot
        per_row = max(int((x1 - x0 - 0.2) / (self.size + 0.1)), 1)
        i, j = self.delivered_count % per_row, self.delivered_count // per_row
        slot = [x0 + 0.15 + self.size / 2 + i * (self.size + 0.1), y0 + 0.15 + self.size / 2 + j * (self.size + 0.1), self.size / 2]
        tid = self.world.target_ids[k]
        p.resetBasePositionAndOrientation(tid, slot, [0, 0, 0, 1], physicsClientId=c)
        p.resetBaseVelocity(tid, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        # park it: static from now on, and out of the way. The filter must come after the
        # mass change: making a body static re-enters it in the broadphase with the default
        # filter, and parked boxes became invisible walls (the ring's rays skip them) in the depot
        p.changeDynamics(tid, -1, mass=0, physicsClientId=c)
        p.setCollisionFilterGroupMask(tid, -1, 0, 0, physicsClientId=c)
        self.state[k] = "delivered"
        self.delivered_count += 1
        return k

    def drop(self, r: int) -> int | None:
        """A dead robot lets go of its load: it falls beside it, back on the floor."""
        k = self.carried_by(r)
        if k is None:
            return None
        c = self.world.client
        p.removeConstraint(self.constraint[k], physicsClientId=c)
        x, y, th = self.robots[r].true_pose()
        p.resetBasePositionAndOrientation(self.world.target_ids[k],
                                          [x - 0.6 * math.cos(th), y - 0.6 * math.sin(th), self.size / 2],
                                          [0, 0, 0, 1], physicsClientId=c)
        p.setCollisionFilterGroupMask(self.world.target_ids[k], -1, 1, 1, physicsClientId=c)
        p.changeDynamics(self.world.target_ids[k], -1, mass=1.0, physicsClientId=c)
        self.state[k], self.by[k] = "floor", -1
        return k
