"""Planar point-to-plane ICP: registers one set of anchors (Nx3) onto another, solving x, y and
yaw only (or x, y alone).

A 3 DOF Gauss-Newton: Open3D's ICP would solve 6 DOF and need its result projected back onto
the plane, and a wrong roll or pitch would leak into x, y, yaw. Correspondences are 3D nearest
neighbours (a shelf top is not matched to the wall behind it); plane normals come from the
target anchors projected to the floor plane (walls and shelf faces are vertical, so they carry
all of the planar information; horizontal patches get no weight). A small damping keeps a
direction the overlap does not constrain (one straight wall: sliding along it) at its prior
value instead of letting it wander. The outcome carries what a caller gates on: matched
anchors, fitness, point-to-plane RMSE and how well the matched normals constrain x and y.
Used by the frame alignment between robots (shared_scene.FrameAligner) and the position fix
(relocalize.Relocalizer).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from testbed.geometry import apply_se2, se2_about

ICP_GATE0_M = 1.5        # first correspondence gate: covers the expected residual drift
ICP_GATE_M = 0.25        # final correspondence gate
ICP_SHRINK = 0.9         # gate shrink per iteration (slow: a wide basin of convergence)
ICP_MAX_ITERS = 60
ICP_HUBER_M = 0.1        # robust kernel scale on point-to-plane residuals
ICP_NEIGHBOURS = 12      # neighbours for a normal
ICP_DAMPING = 1e-3       # prior weight, relative to the data weight
ICP_LEVER_M = 1.0        # length scale turning the yaw damping into metres
FIT_NEAR_M = 1.0         # sender anchors this close to mine after the fit should match
MIN_FITNESS = 0.6        # matched / sender anchors within FIT_NEAR_M of mine
_DAMPING_DIAG = np.diag([1.0, 1.0, ICP_LEVER_M ** 2])   # prior weights of x, y, yaw


@dataclass
class Registration:
    """Outcome of one planar ICP: T maps the given sender points onto mine."""
    T: np.ndarray
    matched: int        # sender anchors within the final gate of one of mine
    fitness: float      # matched / sender anchors within FIT_NEAR_M of mine
    rmse: float         # point-to-plane RMSE of the matched, planar anchors [m]
    constraint: float = 1.0  # weaker / stronger eigenvalue of the x, y information (0: slides)


def _xy_normals(Q: np.ndarray, tree: cKDTree, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals in the floor plane of my anchors Q[at] and a planarity weight in [0, 1]:
    the xy spread of each anchor's 3D neighbours is a line on a vertical surface (weight ~1)
    and a blob on a horizontal one or at a corner (weight ~0)."""
    k = min(ICP_NEIGHBOURS, len(Q))
    _, idx = tree.query(Q[at], k=k)
    nb = Q[idx.reshape(len(at), k)][..., :2]
    d = nb - nb.mean(axis=1, keepdims=True)
    a, b, c = (d[..., 0] ** 2).mean(1), (d[..., 0] * d[..., 1]).mean(1), (d[..., 1] ** 2).mean(1)
    # closed-form eigen decomposition of the 2x2 covariance [[a, b], [b, c]]
    phi = 0.5 * np.arctan2(2 * b, a - c)               # direction of the major axis
    normals = np.column_stack([-np.sin(phi), np.cos(phi)])
    half, rad = (a + c) / 2, np.hypot((a - c) / 2, b)
    lmin, lmax = half - rad, half + rad
    weight = np.clip(1.0 - 4.0 * lmin / np.maximum(lmax, 1e-12), 0.0, 1.0)
    weight[lmax < 1e-6] = 0.0                          # neighbours stacked in one column
    return normals, weight


class _LazyNormals:
    """Normals of my anchors, computed only for those that ever get matched (the kNN query
    is the expensive part, and most of my anchors are never matched)."""

    def __init__(self, Q: np.ndarray, tree: cKDTree):
        self.Q, self.tree = Q, tree
        self.normal = np.zeros((len(Q), 2))
        self.planar = np.zeros(len(Q))
        self.done = np.zeros(len(Q), bool)

    def __call__(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        missing = ~self.done[idx]
        if missing.any():    # after the first iterations, usually all known: skip the sort
            todo = np.unique(idx[missing])
            self.normal[todo], self.planar[todo] = _xy_normals(self.Q, self.tree, todo)
            self.done[todo] = True
        return self.normal[idx], self.planar[idx]


def planar_icp(P: np.ndarray, Q: np.ndarray, solve_yaw: bool = True) -> Registration | None:
    """Planar point-to-plane ICP of sender points P onto my points Q (both Nx3, P already
    in my frame under the current correction). Correspondences are 3D nearest neighbours
    (so a shelf top is not matched to the wall behind it); the solve is x, y, yaw only, or
    x, y with solve_yaw False."""
    if len(P) < 3 or len(Q) < 3:
        return None
    tree = cKDTree(Q)
    normals = _LazyNormals(Q, tree)
    T = np.eye(3)
    P_xy = P[:, :2]
    X = P.astype(np.float64, copy=True)     # P moved by T; its height never changes
    damping = _DAMPING_DIAG if solve_yaw else _DAMPING_DIAG[:2, :2]
    for it in range(ICP_MAX_ITERS):
        gate = max(ICP_GATE_M, ICP_GATE0_M * ICP_SHRINK ** it)
        X[:, :2] = apply_se2(T, P_xy)
        d, idx = tree.query(X, distance_upper_bound=gate)
        ok = np.isfinite(d)
        if np.count_nonzero(ok) < 3:
            return None
        x, q = X[ok, :2], Q[idx[ok], :2]
        n, planar = normals(idx[ok])
        r = np.einsum("ni,ni->n", n, x - q)
        w = planar * np.minimum(1.0, ICP_HUBER_M / np.maximum(np.abs(r), 1e-12))
        w_sum = w.sum()
        if w_sum <= 0:
            return None
        c = (w[:, None] * x).sum(axis=0) / w_sum
        v = x - c
        J = np.empty((len(x), 3))
        J[:, :2] = n
        J[:, 2] = n[:, 1] * v[:, 0] - n[:, 0] * v[:, 1]
        if not solve_yaw:
            J = J[:, :2]
        H = J.T @ (w[:, None] * J) + ICP_DAMPING * w_sum * damping
        delta = -np.linalg.solve(H, J.T @ (w * r))
        if not solve_yaw:
            delta = np.array([delta[0], delta[1], 0.0])
        T = se2_about(delta, c) @ T
        if gate == ICP_GATE_M and np.hypot(delta[0], delta[1]) < 1e-4 and abs(delta[2]) < 1e-5:
            break
    return _score(T, P, Q, tree, normals)


def _score(T, P, Q, tree, normals: _LazyNormals) -> Registration:
    X = np.column_stack([apply_se2(T, P[:, :2]), P[:, 2]])
    d, idx = tree.query(X, distance_upper_bound=FIT_NEAR_M)
    near = np.isfinite(d)
    matched = near & (d <= ICP_GATE_M)
    m = idx[matched]
    n, planar = normals(m)
    r = np.einsum("ni,ni->n", n, X[matched, :2] - Q[m, :2])
    flat = planar >= 0.5
    rmse = float(np.sqrt(np.mean(r[flat] ** 2))) if flat.any() else np.inf
    # how well the matched normals pin x and y down: one straight wall, or parallel shelf
    # faces, leave the direction along them free and the fit slides there
    info = (planar[:, None, None] * n[:, :, None] * n[:, None, :]).sum(axis=0)
    ev = np.linalg.eigvalsh(info)
    constraint = float(ev[0] / ev[1]) if ev[1] > 0 else 0.0
    return Registration(T, int(matched.sum()), float(matched.sum() / max(near.sum(), 1)), rmse, constraint)
