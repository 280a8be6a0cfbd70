"""A MEMS yaw-rate gyro, mounted level, read as the heading increment of each control tick.

The simulator knows the true heading change; the gyro reports it with a scale-factor error
and a bias drawn once per robot (what is left after the usual zero-rate calibration at rest),
a bias random walk, and white rate noise (angle random walk). All terms are multiplied by
noise.scale, so at 0 the gyro is exact. Odometry takes its heading from the gyro and its
translation from the wheels (sensors/odometry.py): wheel odometry's heading is the part
that the wheels' contact (skid in turns, a teammate's shove) spoils most.
"""
from __future__ import annotations

import math

import numpy as np

from testbed.geometry import wrap_angle
from testbed.sensors.settings import GyroConfig


class Gyro:
    def __init__(self, cfg: GyroConfig, scale: float, rng: np.random.Generator, yaw0: float):
        self.cfg, self.s, self.rng = cfg, scale, rng
        self.scale_err = float(rng.normal(0.0, cfg.scale_std * scale))
        self.bias = float(rng.normal(0.0, cfg.bias_std * scale))
        self._yaw = float(yaw0)

    def step(self, true_yaw: float, dt: float) -> tuple[float, float]:
        """Measured heading increment since the last call [rad] and its variance."""
        c, s = self.cfg, self.s
        d_true = float(wrap_angle(true_yaw - self._yaw))
        self._yaw = float(true_yaw)
        if s > 0 and dt > 0:
            self.bias += float(self.rng.normal(0.0, c.bias_walk * s * math.sqrt(dt)))
        white = c.noise_density * s * math.sqrt(dt) if dt > 0 else 0.0
        d = (1 + self.scale_err) * d_true + self.bias * dt
        if white > 0:
            d += float(self.rng.normal(0.0, white))
        # The bias and scale error are systematic; like the wheels' (odometry._covariance),
        # they are reported as if independent per tick, which under-states their long run.
        var = white ** 2 + (c.bias_std * s * dt) ** 2 + (c.scale_std * s * d_true) ** 2
        return d, var
