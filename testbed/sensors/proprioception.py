"""What a robot feels of its own motion each control tick: wheel encoders and the gyro,
combined into one odometry increment (heading from the gyro when it is enabled)."""
from __future__ import annotations

import numpy as np

from testbed.sensors.gyro import Gyro
from testbed.sensors.odometry import OdomStep, WheelOdometry


class Proprioception:
    def __init__(self, cfg, robot, rng: np.random.Generator, pose0):
        s = robot.spec
        r_gyro = rng.spawn(1)[0]   # spawning leaves rng's own draws as they were
        self.robot = robot
        self.odom = WheelOdometry(s.wheel_radius * s.scale, s.track * s.scale,
                                  cfg.sensors.encoder_ticks_per_rev, cfg.noise, rng,
                                  pose0=tuple(pose0))
        g = cfg.sensors.gyro
        self.gyro = Gyro(g, cfg.noise.scale, r_gyro, pose0[2]) if g.enabled else None
        self._wheels = np.array(robot.wheel_angles())

    def step(self, dt: float) -> OdomStep:
        wheels = np.array(self.robot.wheel_angles())
        dl, dr = wheels - self._wheels
        self._wheels = wheels
        heading = self.gyro.step(self.robot.true_pose()[2], dt) if self.gyro else None
        return self.odom.step(dl, dr, dt, heading)
