"""PoseEKF: Jacobians, convergence and consistency (NEES), gating, angle wrapping, relative
updates, and the ATE metrics."""
import math

import numpy as np
import pytest

from testbed.estimation.ate import ate_rmse, drift_percent, path_length
from testbed.estimation.ekf import PoseEKF
from testbed.geometry import compose, relative_pose, wrap_angle


def test_predict_is_the_odometry_composition():
    ekf = PoseEKF((1.0, 2.0, 0.5))
    ekf.predict((0.3, 0.1, 0.2), np.eye(3) * 1e-4)
    assert ekf.pose == pytest.approx(compose((1.0, 2.0, 0.5), (0.3, 0.1, 0.2)))
    assert np.all(np.linalg.eigvalsh(ekf.cov) > 0)


def test_relative_jacobian_matches_finite_differences():
    x = np.array([1.0, -0.5, 0.7, 0.2, 0.3, -0.4]).reshape(6, 1)
    H = PoseEKF._rel_jacobian(x)
    num = np.zeros((3, 6))
    for i in range(6):
        dx = np.zeros((6, 1))
        dx[i] = 1e-6
        num[:, i] = ((PoseEKF._rel_h(x + dx) - PoseEKF._rel_h(x - dx)) / 2e-6)[:, 0]
    assert H == pytest.approx(num, abs=1e-6)


def test_prediction_covariance_matches_monte_carlo():
    delta, Q = np.array([0.4, 0.05, 0.3]), np.diag([0.01, 0.004, 0.02]) ** 2
    P0 = np.diag([0.05, 0.03, 0.1]) ** 2
    ekf = PoseEKF((0.0, 0.0, 1.0), P0)
    ekf.predict(delta, Q)
    rng = np.random.default_rng(0)
    x0 = rng.multivariate_normal([0.0, 0.0, 1.0], P0, 20000)
    d = rng.multivariate_normal(delta, Q, 20000)
    x1 = np.array([compose(a, b) for a, b in zip(x0, d)])
    assert np.cov(x1.T) == pytest.approx(ekf.cov, rel=0.1, abs=1e-5)


def _run(rng, steps=60, R=np.diag([0.1, 0.1, 0.05]) ** 2):
    """Drive an arc with noisy odometry, measure the absolute pose each step."""
    Q = np.diag([0.02, 0.01, 0.01]) ** 2
    true = np.array([0.0, 0.0, 0.0])
    P0 = np.diag([0.5, 0.5, 0.2]) ** 2
    ekf = PoseEKF(true + rng.multivariate_normal(np.zeros(3), P0), P0, gate_chi2=1e9)
    err, nees = [], []
    for _ in range(steps):
        d = np.array([0.2, 0.0, 0.05])
        true = compose(true, d)
        ekf.predict(d + rng.multivariate_normal(np.zeros(3), Q), Q)
        z = true + rng.multivariate_normal(np.zeros(3), R)
        z[2] = wrap_angle(z[2])
        assert ekf.update_pose(z, R)
        e = ekf.pose - true
        e[2] = wrap_angle(e[2])
        err.append(np.linalg.norm(e[:2]))
        nees.append(e @ np.linalg.solve(ekf.cov, e))
    return np.array(err), np.array(nees)


def test_converges_and_is_consistent():
    rng = np.random.default_rng(1)
    runs = [_run(rng) for _ in range(100)]
    err = np.array([r[0] for r in runs])
    nees = np.array([r[1] for r in runs])
    assert err[:, -20:].mean() < 0.5 * err[:, 0].mean()   # error shrinks
    assert err[:, -20:].mean() < 0.1                      # below the measurement noise
    assert 2.6 < nees.mean() < 3.4                        # chi2 with 3 dof: mean 3


def test_gate_rejects_an_outlier_and_keeps_the_state():
    ekf = PoseEKF((0.0, 0.0, 0.0), np.diag([0.01, 0.01, 0.001]))
    R = np.diag([0.05, 0.05, 0.02]) ** 2
    assert ekf.update_pose((0.02, -0.01, 0.01), R)
    before, P = ekf.pose, ekf.cov
    assert not ekf.update_pose((2.0, 0.0, 0.0), R)
    assert ekf.last_d2 > ekf.gate_chi2
    assert np.array_equal(ekf.pose, before) and np.array_equal(ekf.cov, P)


def test_angle_wrapping_across_pi():
    ekf = PoseEKF((0.0, 0.0, math.pi - 0.01), np.diag([0.01, 0.01, 0.01]))
    assert ekf.update_pose((0.0, 0.0, -math.pi + 0.01), np.diag([0.01, 0.01, 0.01]))
    assert abs(abs(ekf.pose[2]) - math.pi) < 0.02       # not pulled through 0
    assert -math.pi <= ekf.pose[2] < math.pi


def test_relative_update_corrects_biased_odometry():
    rng = np.random.default_rng(2)
    Q = np.diag([0.01, 0.01, 0.01]) ** 2
    R = np.diag([0.005, 0.005, 0.002]) ** 2
    true = np.zeros(3)
    ekf, dead = PoseEKF(true), PoseEKF(true)
    for _ in range(40):
        ekf.clone()
        prev = true
        for _ in range(5):
            d = np.array([0.05, 0.0, 0.02])
            true = compose(true, d)
            biased = d + np.array([0.0, 0.0, 0.01])     # odometry turns too much
            ekf.predict(biased, Q)
            dead.predict(biased, Q)
        z = relative_pose(prev, true) + rng.multivariate_normal(np.zeros(3), R)
        assert ekf.update_relative(z, R)
    e_ekf = np.linalg.norm(ekf.pose[:2] - true[:2])
    e_dead = np.linalg.norm(dead.pose[:2] - true[:2])
    assert e_ekf < 0.2 * e_dead
    assert not np.allclose(ekf.clone_pose, ekf.pose)  # the clone stays at the last frame


def test_relative_gate_rejects_a_wrong_increment():
    ekf = PoseEKF()
    ekf.clone()
    ekf.predict((0.25, 0.0, 0.0), np.diag([0.01, 0.01, 0.005]) ** 2)
    assert not ekf.update_relative((0.8, 0.0, 0.0), np.diag([0.01, 0.01, 0.005]) ** 2)
    assert ekf.update_relative((0.26, 0.0, 0.0), np.diag([0.01, 0.01, 0.005]) ** 2)


def test_ate_and_drift():
    t = np.stack([np.linspace(0, 10, 11), np.zeros(11)], axis=1)
    e = t + np.array([0.0, 0.3])
    assert ate_rmse(t, e) == pytest.approx(0.3)
    assert ate_rmse(t, t) == 0.0
    assert path_length(t) == pytest.approx(10.0)
    assert drift_percent(t, e) == pytest.approx(3.0)
    assert drift_percent(t, e, distance=30.0) == pytest.approx(1.0)
    assert math.isnan(drift_percent(t[:1], e[:1]))
    with pytest.raises(ValueError):
        ate_rmse(t, e[:5])


def test_heading_bias_state_learns_a_curving_odometry():
    """Odometry whose straight drive curves (wheel-radius mismatch): exact relative
    measurements let the bias state find the curvature per metre."""
    true_bias = 0.03                                   # rad per metre
    Q = np.diag([0.005, 0.005, 0.002]) ** 2
    R = np.diag([0.005, 0.005, 0.002]) ** 2
    ekf = PoseEKF(heading_bias_std=0.05, bias_walk=0.0)
    true = np.zeros(3)
    for _ in range(40):
        ekf.clone()
        prev = true
        for _ in range(5):
            d = np.array([0.05, 0.0, 0.0])
            true = compose(true, d)
            ekf.predict(d + np.array([0.0, 0.0, true_bias * 0.05]), Q)
        assert ekf.update_relative(relative_pose(prev, true), R)
    assert ekf.heading_bias == pytest.approx(true_bias, abs=0.005)
    assert abs(wrap_angle(ekf.pose[2] - true[2])) < 0.01
    assert PoseEKF().heading_bias == 0.0


def test_consistency_counts_errors_inside_the_filter_bound():
    from testbed.estimation.ate import consistency

    rng = np.random.default_rng(0)
    n = 4000
    P = np.tile(np.diag([0.04, 0.01, 0.0025]), (n, 1, 1))
    true = np.zeros((n, 3))
    honest = rng.multivariate_normal(np.zeros(3), P[0], n)
    c = consistency(true, honest, P)
    assert c["inside_95_pos"] == pytest.approx(0.95, abs=0.015)
    assert c["inside_95_heading"] == pytest.approx(0.95, abs=0.015)
    assert c["nees_pos_median"] == pytest.approx(2 * np.log(2), rel=0.1)   # chi2(2) median
    sure = consistency(true, 5 * honest, P)       # errors 5x what the filter believes
    assert sure["inside_95_pos"] < 0.4 and sure["inside_95_heading"] < 0.4
