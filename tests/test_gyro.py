"""The gyro: exact when noiseless, the statistics its model says, and odometry's heading
taken from it (translation still from the wheels)."""
import math

import numpy as np
import pytest

from testbed.sensors.gyro import Gyro
from testbed.sensors.odometry import WheelOdometry
from testbed.sensors.settings import GyroConfig, NoiseConfig

DT = 0.1


def gyro(seed=0, scale=1.0, **cfg):
    return Gyro(GyroConfig(**cfg), scale, np.random.default_rng(seed), yaw0=0.0)


def test_noiseless_gyro_is_exact_across_the_wrap():
    g = gyro(scale=0.0)
    yaws = np.cumsum(np.full(100, 0.2))             # 20 rad: wraps past pi several times
    total = 0.0
    for y in yaws:
        d, var = g.step(float(np.angle(np.exp(1j * y))), DT)
        total += d
        assert var == 0.0
    assert total == pytest.approx(yaws[-1], abs=1e-9)


def test_white_noise_is_angle_random_walk():
    nd = 1e-3
    g = gyro(seed=1, noise_density=nd, bias_std=0.0, bias_walk=0.0, scale_std=0.0)
    d = np.array([g.step(0.0, DT)[0] for _ in range(20000)])
    assert d.mean() == pytest.approx(0.0, abs=4 * nd * math.sqrt(DT) / math.sqrt(len(d)))
    assert d.std() == pytest.approx(nd * math.sqrt(DT), rel=0.03)


def test_bias_and_scale_are_drawn_once_per_robot():
    errs = []
    for seed in range(400):
        g = gyro(seed=seed, noise_density=0.0, bias_walk=0.0, bias_std=1e-3, scale_std=0.01)
        d1 = g.step(0.5, DT)[0]                      # turning: scale and bias
        d2 = g.step(0.5, DT)[0]                      # standing: bias only
        assert d2 == pytest.approx(g.bias * DT)
        errs.append((d1 - g.bias * DT) / 0.5 - 1.0)
    assert np.std(errs) == pytest.approx(0.01, rel=0.15)


def test_noise_scales_with_noise_scale():
    g = gyro(seed=2, scale=0.5, noise_density=1e-3, bias_std=0.0, bias_walk=0.0)
    d = np.array([g.step(0.0, DT)[0] for _ in range(20000)])
    assert d.std() == pytest.approx(0.5e-3 * math.sqrt(DT), rel=0.03)


def test_odometry_takes_the_gyro_heading_and_the_wheel_distance():
    R, B = 0.08, 0.33
    o = WheelOdometry(R, B, 10 ** 6, NoiseConfig(scale=0.0), np.random.default_rng(0))
    # the wheels say a gentle left arc; the gyro says the robot turned twice as far
    dl, dr = 1.0, 1.2
    wheel_th = R * (dr - dl) / B
    st = o.step(dl, dr, DT, heading=(2 * wheel_th, 1e-6))
    assert st.delta[2] == pytest.approx(2 * wheel_th)
    assert math.hypot(*st.delta[:2]) == pytest.approx(R * (dl + dr) / 2, rel=1e-3)
    assert math.atan2(st.delta[1], st.delta[0]) == pytest.approx(wheel_th, rel=1e-3)
    assert st.cov[2, 2] == pytest.approx(1e-6, rel=1e-3)
    assert np.all(np.linalg.eigvalsh(st.cov) > 0)
    assert st.wheel_delta[2] == pytest.approx(wheel_th)   # the wheels' own increment is kept
    assert o.step(dl, dr, DT).wheel_delta is None          # without a gyro it is delta itself
    back = WheelOdometry(R, B, 10 ** 6, NoiseConfig(scale=0.0), np.random.default_rng(0))
    st = back.step(-1.0, -1.0, DT, heading=(0.0, 1e-6))
    assert st.delta[0] == pytest.approx(-R) and abs(st.delta[1]) < 1e-12
