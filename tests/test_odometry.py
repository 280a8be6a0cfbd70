"""Wheel odometry: exact when noiseless, alpha-model spread, systematic curvature, slip."""
import math

import numpy as np
import pytest

from testbed.sensors.odometry import WheelOdometry, alpha_stds, arc_increment, decompose
from testbed.sensors.settings import NoiseConfig

R, B, TPR = 0.08, 0.42, 2048
TICK_M = 2 * math.pi / TPR * R          # wheel travel of one encoder tick
QUIET = dict(alpha=(0.0, 0.0, 0.0, 0.0), wheel_radius_std=0.0, track_std=0.0,
             slip_accel=0.0, slip_turn=0.0)


def odo(seed=0, tpr=TPR, **noise):
    return WheelOdometry(R, B, tpr, NoiseConfig(**noise), np.random.default_rng(seed))


def test_noiseless_straight_drive_is_exact_up_to_ticks():
    o = odo(scale=0.0)
    for _ in range(100):
        st = o.step(0.5, 0.5, 0.1)
    assert st.pose[0] == pytest.approx(R * 50.0, abs=TICK_M)
    assert st.pose[1] == 0.0 and st.pose[2] == 0.0


def test_noiseless_turn_in_place_and_arc():
    o = odo(scale=0.0)
    for _ in range(10):
        st = o.step(-0.3, 0.3, 0.1)
    assert st.pose[2] == pytest.approx(2 * R * 0.3 * 10 / B, abs=2 * TICK_M / B)
    assert np.hypot(*st.pose[:2]) < 2 * TICK_M     # floor() of +-angles: one tick apart

    o = odo(scale=0.0)
    dl, dr, n = 0.2, 0.4, 50                       # constant-curvature arc
    for _ in range(n):
        st = o.step(dl, dr, 0.1)
    th = R * (dr - dl) * n / B
    rad = B * (dl + dr) / (2 * (dr - dl))          # turning radius
    assert st.pose[2] == pytest.approx(th, abs=2 * TICK_M / B)
    assert st.pose[0] == pytest.approx(rad * math.sin(th), abs=3 * TICK_M)
    assert st.pose[1] == pytest.approx(rad * (1 - math.cos(th)), abs=3 * TICK_M)


def test_ticks_quantise_and_carry_fractions():
    o = odo(scale=0.0)
    half_tick = math.pi / TPR
    deltas = [o.step(half_tick, half_tick, 0.1).delta[0] for _ in range(10)]
    assert deltas[0] == 0.0                        # half a tick: nothing yet
    assert sum(deltas) == pytest.approx(5 * TICK_M)  # but nothing is lost either


def test_alpha_model_spread_matches_formula():
    alpha = (0.05, 0.01, 0.04, 0.02)
    o = odo(seed=3, tpr=10 ** 7, **dict(QUIET, alpha=alpha))
    dl, dr = 0.5, 0.8                              # wheel rotation per call [rad]
    clean = arc_increment(R * dl, R * dr, B)
    r1, t, r2 = decompose(clean)
    sd = alpha_stds(alpha, r1, t, r2)
    samples = np.array([decompose(o.step(dl, dr, 0.1).delta) for _ in range(6000)])
    got = samples.std(axis=0)
    assert got == pytest.approx(sd, rel=0.05)
    tol = 4 * max(sd) / np.sqrt(6000) + 1e-6
    assert samples.mean(axis=0) == pytest.approx([r1, t, r2], abs=tol)


def test_alpha_noise_scales_with_scale():
    alpha = (0.05, 0.01, 0.04, 0.02)
    o = odo(seed=4, tpr=10 ** 7, **dict(QUIET, alpha=alpha, scale=0.5))
    clean = decompose(arc_increment(R * 0.5, R * 0.8, B))
    sd = alpha_stds(alpha, *clean, scale=0.5)
    got = np.array([decompose(o.step(0.5, 0.8, 0.1).delta) for _ in range(4000)]).std(axis=0)
    assert got == pytest.approx(sd, rel=0.06)


def test_wheel_radius_mismatch_bends_a_straight_drive():
    o = odo(seed=7, **dict(QUIET, wheel_radius_std=0.01))
    assert o.eps_l != o.eps_r
    n, dphi = 200, 0.5
    for _ in range(n):
        st = o.step(dphi, dphi, 0.1)
    dist_l, dist_r = R * dphi * n * (1 + o.eps_l), R * dphi * n * (1 + o.eps_r)
    th = (dist_r - dist_l) / B                     # what the odometry must report
    assert abs(th) > 0.01
    assert st.pose[2] == pytest.approx(th, abs=2 * TICK_M / B)
    # on a circle of curvature th / s
    s = 0.5 * (dist_l + dist_r)
    assert st.pose[0] == pytest.approx(s * math.sin(th) / th, abs=3 * TICK_M)
    assert st.pose[1] == pytest.approx(s * (1 - math.cos(th)) / th, abs=3 * TICK_M)


def test_track_mismatch_scales_turns():
    o = odo(seed=8, **dict(QUIET, track_std=0.05))
    for _ in range(15):
        st = o.step(-0.2, 0.2, 0.1)
    true_th = 2 * R * 0.2 * 15 / B
    assert st.pose[2] == pytest.approx(true_th / (1 + o.eps_t), abs=2 * TICK_M / B)
    assert abs(o.eps_t) > 1e-3


def test_slip_over_reports_when_accelerating_and_turning():
    o = odo(seed=9, **dict(QUIET, slip_accel=0.05))
    total = sum(o.step(phi, phi, 0.1).delta[0] for phi in np.linspace(0.0, 3.0, 20))
    true = R * np.linspace(0.0, 3.0, 20).sum()
    assert total > true + 5 * TICK_M               # wheels spun more than the ground moved
    steady = odo(seed=9, **dict(QUIET, slip_accel=0.05))
    steady.step(1.0, 1.0, 0.1)                     # get to speed first
    d = sum(steady.step(1.0, 1.0, 0.1).delta[0] for _ in range(20))
    assert d == pytest.approx(R * 20, abs=2 * TICK_M)  # constant speed: no slip
    turning = odo(seed=9, **dict(QUIET, slip_turn=0.05))
    th = sum(turning.step(-1.0, 1.0, 0.1).delta[2] for _ in range(20))
    assert th > 2 * R * 20 / B * 1.01


def test_covariance_psd_and_consistent_with_noise():
    o = odo(seed=1)
    st = o.step(0.5, 0.6, 0.1)
    assert st.cov.shape == (3, 3)
    assert np.all(np.linalg.eigvalsh(st.cov) > 0)
    still = odo(scale=0.0).step(0.5, 0.6, 0.1).cov
    assert np.trace(still) < 1e-9 < np.trace(st.cov)  # scale 0: no noise term left


def test_same_seed_is_deterministic():
    a = [odo(seed=5).step(0.4, 0.5, 0.1).pose for _ in range(3)]
    b = [odo(seed=5).step(0.4, 0.5, 0.1).pose for _ in range(3)]
    assert np.array_equal(np.array(a), np.array(b))


def test_backwards_drive_decomposes_with_small_rot1():
    r1, t, r2 = decompose(np.array([-0.1, -0.001, 0.0]))
    assert t < 0 and abs(r1) < 0.02 and abs(r1 + r2) < 1e-12
