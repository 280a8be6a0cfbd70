"""Wheel odometry from noisy encoder ticks of a differential drive.

The simulator knows the true wheel rotations; the URDF geometry is exact, so the robot really
moves by the kinematics of those rotations (plus whatever slip the physics does). What the
robot's own odometry reports differs in four ways, applied in this order:
  1. slip: when accelerating or turning hard a wheel turns more than the ground moves under
     it, so the encoder over-reports (exponential fraction, mean slip_accel |a| + slip_turn |w|);
  2. systematic error: each robot's wheels differ from the nominal geometry it believes in,
     modelled as measured wheel angles times (1 + eps_l), (1 + eps_r) and a track of
     track (1 + eps_t) in the kinematics; eps are drawn once per robot;
  3. encoder quantisation: the continuous angle is floored to whole ticks (deterministic,
     fractional ticks carry over);
  4. random error: the probabilistic-robotics alpha model on the (rot1, trans, rot2)
     decomposition of the increment.
All error terms are multiplied by noise.scale; scale 0 gives the true motion up to ticks.

Note: the alpha-model spread is per call, so its effect on a trajectory depends on the rate
the odometry is stepped at (call it at the fixed control rate).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from testbed.geometry import compose, wrap_angle
from testbed.sensors.settings import NoiseConfig


def arc_increment(d_left: float, d_right: float, track: float) -> np.ndarray:
    """Robot-frame pose increment (dx, dy, dtheta) of a diff drive whose wheels roll d_left,
    d_right metres (constant-curvature arc)."""
    ds, dth = 0.5 * (d_left + d_right), (d_right - d_left) / track
    if abs(dth) < 1e-9:
        return np.array([ds, ds * dth / 2, dth])
    return np.array([ds * math.sin(dth) / dth, ds * (1 - math.cos(dth)) / dth, dth])


def decompose(delta) -> tuple[float, float, float]:
    """(rot1, trans, rot2) of an increment; trans is negative when driving backwards so
    rot1 stays within +-pi/2."""
    dx, dy, dth = delta
    trans = math.hypot(dx, dy)
    if trans < 1e-12:
        return 0.0, 0.0, float(dth)
    rot1 = math.atan2(dy, dx)
    if dx < 0:  # backwards: the same line, heading flipped
        rot1, trans = float(wrap_angle(rot1 + math.pi)), -trans
    return rot1, trans, float(wrap_angle(dth - rot1))


def recompose(rot1: float, trans: float, rot2: float) -> np.ndarray:
    return np.array([trans * math.cos(rot1), trans * math.sin(rot1), rot1 + rot2])


def alpha_stds(alpha, rot1: float, trans: float, rot2: float, scale: float = 1.0):
    """Stds of (rot1, trans, rot2) by the probabilistic-robotics odometry model."""
    a1, a2, a3, a4 = alpha
    return (scale * math.sqrt(a1 * rot1 ** 2 + a2 * trans ** 2),
            scale * math.sqrt(a3 * trans ** 2 + a4 * (rot1 ** 2 + rot2 ** 2)),
            scale * math.sqrt(a1 * rot2 ** 2 + a2 * trans ** 2))


@dataclass
class OdomStep:
    delta: np.ndarray  # (dx, dy, dtheta) in the robot frame at the previous pose
    pose: np.ndarray   # accumulated (x, y, theta) in the odometry frame
    cov: np.ndarray    # 3x3 covariance of delta, for the EKF
    wheel_delta: np.ndarray | None = None  # the wheels' own increment; None: it is delta


class WheelOdometry:
    def __init__(self, wheel_radius: float, track: float, ticks_per_rev: int,
                 noise: NoiseConfig, rng: np.random.Generator, pose0=(0.0, 0.0, 0.0)):
        self.r, self.track, self.noise, self.rng = wheel_radius, track, noise, rng
        self.tick_rad = 2 * math.pi / ticks_per_rev
        s = noise.scale
        # Per-robot systematic error, fixed for its life.
        self.eps_l, self.eps_r = (float(e) for e in rng.normal(0.0, noise.wheel_radius_std * s, 2))
        self.eps_t = float(rng.normal(0.0, noise.track_std * s))
        self._angle = np.zeros(2)        # measured (slipped, mis-scaled) wheel angles, continuous
        self._ticks = np.zeros(2, dtype=np.int64)
        self._v_prev = 0.0               # robots start at rest
        self.pose = np.asarray(pose0, dtype=float).copy()

    def step(self, dphi_left: float, dphi_right: float, dt: float, heading=None) -> OdomStep:
        """One control tick: true wheel rotation deltas [rad] over dt seconds. heading: a
        measured heading increment and its variance (sensors/gyro.py), which then replaces
        the wheels' (the wheels still give the distance driven); the wheels' own increment
        is kept as wheel_delta, for the wheel-odometry track."""
        nz, s, r = self.noise, self.noise.scale, self.r
        dphi = np.array([dphi_left, dphi_right], dtype=float)

        slip_mean = 0.0
        if dt > 0:
            v = r * dphi.sum() / (2 * dt)
            w = r * (dphi[1] - dphi[0]) / (self.track * dt)
            slip_mean = min(0.5, s * (nz.slip_accel * abs(v - self._v_prev) / dt
                                      + nz.slip_turn * abs(w)))
            self._v_prev = v
        slip = self.rng.exponential(slip_mean, 2) if slip_mean > 0 else np.zeros(2)

        self._angle += dphi * (1 + slip) * (1 + np.array([self.eps_l, self.eps_r]))
        ticks = np.floor(self._angle / self.tick_rad).astype(np.int64)
        d_wheel = (ticks - self._ticks) * self.tick_rad * r  # metres rolled, as measured
        self._ticks = ticks

        track_used = self.track * (1 + self.eps_t)
        delta = arc_increment(d_wheel[0], d_wheel[1], track_used)
        rot1, trans, rot2 = decompose(delta)
        sd = alpha_stds(nz.alpha, rot1, trans, rot2, s)
        if s > 0:
            delta = recompose(rot1 + self.rng.normal(0, sd[0]), trans + self.rng.normal(0, sd[1]),
                              rot2 + self.rng.normal(0, sd[2]))
        var_w = self._wheel_variances(d_wheel, slip_mean)
        wheel_delta = None
        if heading is None:
            cov = self._covariance(rot1, trans, sd, d_wheel, var_w, delta[2], track_used)
        else:
            dth, var_th = heading
            wheel_delta = delta
            trans = math.copysign(math.hypot(delta[0], delta[1]), delta[0])
            delta = recompose(0.5 * dth, trans, 0.5 * dth)   # a chord at half the turn
            cov = _chord_covariance(trans, dth, sd[1] ** 2 + 0.25 * var_w.sum(), var_th)
        self.pose = compose(self.pose, delta)
        return OdomStep(delta=delta, pose=self.pose.copy(), cov=cov, wheel_delta=wheel_delta)

    def _wheel_variances(self, d_wheel, slip_mean) -> np.ndarray:
        """Per-wheel variance of the distance rolled [m^2] from radius mismatch and slip.
        No term for tick quantisation: fractional ticks carry over, so its error is bounded
        (under one tick) and does not accumulate; per tick it would add up to a random walk
        that makes a noiseless odometry look uncertain (and the filter follow ICP instead)."""
        rel_var = (self.noise.wheel_radius_std * self.noise.scale) ** 2 + 2 * slip_mean ** 2
        return d_wheel ** 2 * rel_var

    def _covariance(self, rot1, trans, sd, d_wheel, var_w, dth, track_used) -> np.ndarray:
        """Alpha-model covariance mapped to (dx, dy, dtheta), plus the wheel-level terms
        (radius mismatch, slip) and the track mismatch. The systematic
        terms are treated as independent per tick: that is all an EKF over (x, y, theta) can
        hold, and it under-states their long-run effect."""
        c, sn = math.cos(rot1), math.sin(rot1)
        J = np.array([[c, -trans * sn, 0.0], [sn, trans * c, 0.0], [0.0, 1.0, 1.0]])
        # columns of J: trans, rot1, rot2 -> order the variances the same way
        cov = J @ np.diag([sd[1] ** 2, sd[0] ** 2, sd[2] ** 2]) @ J.T

        s = self.noise.scale
        b = track_used
        ds = 0.5 * d_wheel.sum()
        Jw = np.array([[0.5, 0.5],
                       [dth / 4 - ds / (2 * b), dth / 4 + ds / (2 * b)],
                       [-1 / b, 1 / b]])
        cov += Jw @ np.diag(var_w) @ Jw.T
        cov[2, 2] += (dth * self.noise.track_std * s) ** 2
        return cov + np.eye(3) * 1e-12


def _chord_covariance(trans: float, dth: float, var_t: float, var_th: float) -> np.ndarray:
    """Covariance of (dx, dy, dtheta) = (t cos(th/2), t sin(th/2), th) for independent
    distance t and heading increment th."""
    c, sn = math.cos(0.5 * dth), math.sin(0.5 * dth)
    J = np.array([[c, -0.5 * trans * sn], [sn, 0.5 * trans * c], [0.0, 1.0]])
    return J @ np.diag([var_t, var_th]) @ J.T + np.eye(3) * 1e-12
