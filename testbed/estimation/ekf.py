"""Planar pose EKF on filterpy's ExtendedKalmanFilter.

State: the current pose (x, y, theta) and a clone of the pose taken at the last camera frame
(stochastic cloning). The clone lets the filter use a *relative* measurement, the ICP
increment between two frames, with the right correlations: h(x) = pose in the clone's frame.
Absolute pose measurements (H = [I 0]) work on the same state.
"""
from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from testbed.geometry import relative_pose, wrap_angle


def _wrap_residual(a, b):
    y = a - b
    y[2] = wrap_angle(y[2])
    return y


def _wrap_heading(a, b):
    return wrap_angle(a - b)


HEADING_GATE_CHI2 = 10.83   # chi2, 1 dof, 99.9 %


class _CloneEKF(ExtendedKalmanFilter):
    """filterpy EKF whose state prediction is the nonlinear odometry motion of the first
    three states (filterpy's predict_x is linear F x + B u)."""

    has_bias = False

    def predict_x(self, u=0):
        x, y, th = self.x[:3, 0]
        c, s = math.cos(th), math.sin(th)
        dth = u[2] - (self.x[3, 0] * u[0] if self.has_bias else 0.0)
        self.x[0, 0] = x + c * u[0] - s * u[1]
        self.x[1, 0] = y + s * u[0] + c * u[1]
        self.x[2, 0] = float(wrap_angle(th + dth))


class PoseEKF:
    """heading_bias_std > 0 adds a state b: the odometry's heading error per metre driven
    forward (left/right wheel-radius mismatch makes a straight drive curve), so that the
    relative ICP updates can learn and remove it; bias_walk is its random walk per sqrt(m)."""

    def __init__(self, pose0=(0.0, 0.0, 0.0), cov0=None, gate_chi2: float = 11.34,
                 heading_bias_std: float = 0.0, bias_walk: float = 0.0):
        self.gate_chi2 = gate_chi2
        self.has_bias = heading_bias_std > 0
        n = 7 if self.has_bias else 6
        self.n, self.c = n, slice(n - 3, n)   # the clone is always the last three states
        self.bias_walk = bias_walk
        self.kf = _CloneEKF(dim_x=n, dim_z=3)
        self.kf.has_bias = self.has_bias
        P0 = np.diag([1e-6, 1e-6, 1e-8]) if cov0 is None else np.asarray(cov0, float)
        x = np.zeros(n)
        x[:3] = x[self.c] = pose0
        P = np.zeros((n, n))
        P[:3, :3] = P[self.c, self.c] = P[:3, self.c] = P[self.c, :3] = P0
        if self.has_bias:
            P[3, 3] = heading_bias_std ** 2
        self.kf.x, self.kf.P = x.reshape(n, 1), P
        self.last_d2 = float("nan")  # squared Mahalanobis distance of the last update

    @property
    def pose(self) -> np.ndarray:
        return self.kf.x[:3, 0].copy()

    @property
    def cov(self) -> np.ndarray:
        return self.kf.P[:3, :3].copy()

    @property
    def clone_pose(self) -> np.ndarray:
        return self.kf.x[self.c, 0].copy()

    @property
    def heading_bias(self) -> float:
        return float(self.kf.x[3, 0]) if self.has_bias else 0.0

    def predict(self, delta, Q) -> None:
        """Move by a robot-frame increment (dx, dy, dtheta) with covariance Q (3x3)."""
        delta = np.asarray(delta, float)
        th = self.kf.x[2, 0]
        c, s = math.cos(th), math.sin(th)
        F = np.eye(self.n)
        F[0, 2] = -s * delta[0] - c * delta[1]
        F[1, 2] = c * delta[0] - s * delta[1]
        G = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # d pose / d delta
        Qx = np.zeros((self.n, self.n))
        Qx[:3, :3] = G @ np.asarray(Q, float) @ G.T
        if self.has_bias:
            F[2, 3] = -delta[0]
            Qx[3, 3] = self.bias_walk ** 2 * abs(delta[0])
        self.kf.F, self.kf.Q = F, Qx
        self.kf.predict(u=delta)

    def clone(self) -> None:
        """Start a new relative-measurement interval at the current pose."""
        x, P, c = self.kf.x, self.kf.P, self.c
        x[c] = x[:3]
        P[c, :] = P[:3, :]
        P[:, c] = P[:, :3]
        P[c, c] = P[:3, :3]

    def update_pose(self, z, R) -> bool:
        """Absolute pose measurement (x, y, theta); False when the gate rejects it."""
        H = np.zeros((3, self.n))
        H[:, :3] = np.eye(3)
        return self._update(z, R, lambda x: H, lambda x: x[:3].copy())

    def update_heading(self, yaw: float, var: float) -> bool:
        """Absolute heading measurement; False when the gate (chi2, 1 dof) rejects it."""
        H = np.zeros((1, self.n))
        H[0, 2] = 1.0
        return self._update([yaw], [[var]], lambda x: H, lambda x: x[2:3].copy(), gate=HEADING_GATE_CHI2)

    def update_position_ci(self, z, R) -> float:
        """Position measurement (x, y) whose error may be correlated with the filter's in ways
        nobody tracks (a teammate's map may hold what it learnt from me): covariance
        intersection. omega weighs the filter against the measurement, chosen to minimise the
        determinant of the fused position covariance; the update is then a Kalman update with
        the position's covariance divided by omega and R by (1 - omega), consistent whatever
        the correlation. Only the position's part of the state covariance is inflated (P grows
        by (1/omega - 1) P H' Pxx^-1 H P): the heading and the clone keep their variance given
        the position, so repeated fixes do not inflate what they do not measure. Returns omega."""
        P = self.kf.P
        A = np.linalg.inv(P[:2, :2])
        B = np.linalg.inv(np.asarray(R, float))
        omegas = np.linspace(0.02, 0.98, 49)
        w = float(omegas[np.argmax([np.linalg.det(o * A + (1 - o) * B) for o in omegas])])
        H = np.zeros((2, self.n))
        H[:, :2] = np.eye(2)
        PH = P[:, :2]
        self.kf.P = P + (1 / w - 1) * PH @ A @ PH.T
        self._update(z, np.asarray(R, float) / (1 - w), lambda x: H, lambda x: x[:2].copy(), gate=np.inf)
        return w

    def inflate_heading(self, var: float) -> None:
        """Add var to the heading's variance: evidence that the heading is off by more than
        the filter believes (the Manhattan heading's confirmed correction)."""
        self.kf.P[2, 2] += var

    def update_relative(self, z, R) -> bool:
        """Measured pose of the current state in the frame of the clone (e.g. the ICP
        increment since the last frame); False when the gate rejects it."""
        return self._update(z, R, self._rel_jacobian, self._rel_h)

    @staticmethod
    def _rel_h(x):
        return relative_pose(x[-3:, 0], x[:3, 0]).reshape(3, 1)

    @staticmethod
    def _rel_jacobian(x):
        h = relative_pose(x[-3:, 0], x[:3, 0])
        c, s = math.cos(x[-1, 0]), math.sin(x[-1, 0])
        Rt = np.array([[c, s], [-s, c]])
        H = np.zeros((3, len(x)))
        H[:2, :2], H[:2, -3:-1] = Rt, -Rt
        H[0, -1], H[1, -1] = h[1], -h[0]
        H[2, 2], H[2, -1] = 1.0, -1.0
        return H

    def _update(self, z, R, HJacobian, Hx, gate: float | None = None) -> bool:
        z = np.asarray(z, float).reshape(-1, 1)
        R = np.asarray(R, float)
        residual = {3: _wrap_residual, 1: _wrap_heading}.get(len(z), np.subtract)
        H = HJacobian(self.kf.x)
        y = residual(z.copy(), Hx(self.kf.x))
        S = H @ self.kf.P @ H.T + R
        self.last_d2 = float((y.T @ np.linalg.solve(S, y))[0, 0])
        if not np.isfinite(self.last_d2) or self.last_d2 > (self.gate_chi2 if gate is None else gate):
            return False
        self.kf.update(z, HJacobian, Hx, R=R, residual=residual)
        self.kf.x[2, 0] = float(wrap_angle(self.kf.x[2, 0]))
        self.kf.x[-1, 0] = float(wrap_angle(self.kf.x[-1, 0]))
        return True
