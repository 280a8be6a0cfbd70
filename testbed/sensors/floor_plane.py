"""The floor plane seen in a robot-frame cloud, and the cloud levelled on it.

The base pitches by a degree or two on its casters when it accelerates, brakes or carries a
box; the camera pitches with it, so under a level-camera model the floor climbs with range
(5 cm at 2 m) and passes any fixed height cut, and walls lean. KISS-ICP's clouds, the anchors
and the BEV edges are levelled here before their floor cut (perception/mapping.py fits the
same plane per pixel for the occupancy grid)."""
from __future__ import annotations

import math

import numpy as np

Levelling = tuple[np.ndarray, float]   # rotation R and height shift dz: level = p @ R.T, z -= dz


def floor_levelling(p: np.ndarray, band: float = 0.03, max_tilt: float = 0.05,
                    trials: int = 40) -> Levelling | None:
    """The rotation R and height shift dz that lay the floor seen in a robot-frame cloud at
    z = 0 (level = p @ R.T, then z -= dz); None with too few floor points or an implausible
    plane.

    The floor plane is found by a small RANSAC among the points a tilt of at most max_tilt
    allows (fixed sample seed: deterministic), refined by least squares on its inliers."""
    horiz = np.hypot(p[:, 0], p[:, 1])
    q = p[np.abs(p[:, 2]) < band + max_tilt * horiz]
    if len(q) < 30:
        return None
    idx = np.random.default_rng(0).integers(0, len(q), (trials, 3))
    a, b, c = q[idx[:, 0]], q[idx[:, 1]], q[idx[:, 2]]
    nrm = _cross(b - a, c - a)
    length = np.linalg.norm(nrm, axis=1)
    good = length > 1e-6
    if not good.any():
        return None
    nrm, a = nrm[good] / length[good, None], a[good]
    d = q @ nrm.T - np.einsum("ij,ij->i", a, nrm)                    # points x trials
    best = np.argmax(np.count_nonzero(np.abs(d) < band, axis=0))
    inl = np.abs(d[:, best]) < band
    A = np.column_stack([q[inl, 0], q[inl, 1], np.ones(inl.sum())])
    (ga, gb, gc), *_ = np.linalg.lstsq(A, q[inl, 2], rcond=None)
    if inl.sum() < 30 or math.hypot(ga, gb) > max_tilt or abs(gc) > 0.1:
        return None
    n = np.array([-ga, -gb, 1.0]) / math.sqrt(ga * ga + gb * gb + 1.0)   # floor normal
    # rotation axis * sin(angle), taking n to +z: n x (0, 0, 1), spelled out as np.cross does
    v = np.array([n[1] * 1.0 - n[2] * 0.0, n[2] * 0.0 - n[0] * 1.0, n[0] * 0.0 - n[1] * 0.0])
    s = float(np.linalg.norm(v))
    if s < 1e-9:
        return np.eye(3), gc
    k = v / s
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    R = np.eye(3) + s * Kx + (1 - n[2]) * Kx @ Kx                      # Rodrigues
    return R, gc * n[2]   # (0, 0, gc) lies on the plane; rotated, it sits at height gc n_z


def _cross(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Row-wise cross product of two Nx3 arrays: np.cross's own products and differences,
    without its per-call broadcasting overhead (it dominated for 40 rows)."""
    out = np.empty_like(u)
    out[:, 0] = u[:, 1] * w[:, 2] - u[:, 2] * w[:, 1]
    out[:, 1] = u[:, 2] * w[:, 0] - u[:, 0] * w[:, 2]
    out[:, 2] = u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]
    return out


def apply_levelling(p: np.ndarray, levelling: Levelling | None) -> np.ndarray:
    """A robot-frame cloud under floor_levelling's result (None: unchanged)."""
    if levelling is None:
        return p
    R, dz = levelling
    out = p @ R.T
    out[:, 2] -= dz
    return out


def level_on_floor(p: np.ndarray, **kwargs) -> np.ndarray:
    """The cloud rotated (and shifted) so that the floor seen in it lies at z = 0."""
    return apply_levelling(p, floor_levelling(p, **kwargs))
