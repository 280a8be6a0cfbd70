"""ICP front end and Localizer on synthetic depth clouds ray-cast in numpy (no simulator)."""
import math

import numpy as np
import pytest

from testbed.estimation.icp import IcpFrontEnd, Localizer, normal_scatter
from testbed.estimation.settings import EstimationConfig
from testbed.geometry import compose
from testbed.sensors.camera_model import (Intrinsics, T_robot_camera, depth_to_points_robot,
                                          pixel_grid)
from testbed.sensors.depth_noise import DepthNoise
from testbed.sensors.settings import DepthNoiseConfig

AXLE_Z = 0.08          # robot frame origin above the ground (diffbot: base at the wheel axle)
CAM = (0.22, 0.32)     # camera x, z in the robot frame
K = Intrinsics.from_fov(128, 96, 80.0)
T_RC = T_robot_camera(*CAM)


def box(x0, y0, x1, y1, h):
    return (x0, y0, 0.0), (x1, y1, h)


def room():
    """10 x 8 m room: walls, a central island, corner boxes, a shelf and a pillar. The loop
    of ellipse_poses() runs in the free ring around the island."""
    b = [box(-0.1, -0.1, 10.1, 0.0, 2.5), box(-0.1, 8.0, 10.1, 8.1, 2.5),
         box(-0.1, 0.0, 0.0, 8.0, 2.5), box(10.0, 0.0, 10.1, 8.0, 2.5),
         box(4.2, 3.4, 5.8, 4.6, 1.0), box(0.5, 0.5, 1.2, 1.0, 0.8),
         box(8.6, 6.8, 9.4, 7.5, 2.0), box(8.8, 0.6, 9.4, 1.4, 2.0),
         box(0.6, 6.6, 1.4, 7.4, 1.5), box(3.0, 7.3, 7.0, 7.8, 2.0), box(3.2, 4.9, 3.5, 5.2, 2.0)]
    return np.array([lo for lo, _ in b]), np.array([hi for _, hi in b])


def ellipse_poses(n, step=0.05, a=2.8, b=2.0, centre=(5.0, 4.0)):
    """n + 1 true poses about `step` metres apart on an anticlockwise ellipse, heading along
    the path; starts at the bottom of the ellipse heading +x."""
    phi = [-math.pi / 2]
    for _ in range(n):
        speed = math.hypot(a * math.sin(phi[-1]), b * math.cos(phi[-1]))
        phi.append(phi[-1] + step / speed)
    phi = np.array(phi)
    x, y = centre[0] + a * np.cos(phi), centre[1] + b * np.sin(phi)
    th = np.arctan2(b * np.cos(phi), -a * np.sin(phi))
    return np.stack([x, y, th], axis=1)


def corridor():
    """Two long parallel walls: forward motion is unobservable."""
    b = [box(-50, 1.5, 50, 1.6, 2.5), box(-50, -1.6, 50, -1.5, 2.5)]
    return np.array([lo for lo, _ in b]), np.array([hi for _, hi in b])


def render_depth(pose, boxes, floor=True):
    """Metric depth image (NaN where nothing is hit) seen from robot pose (x, y, theta)."""
    lo, hi = boxes
    xn, yn = pixel_grid(K)
    d_opt = np.stack([xn.ravel(), yn.ravel(), np.ones(xn.size)], axis=1)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    R_wr = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    d = d_opt @ (R_wr @ T_RC[:3, :3]).T          # ray directions, depth = t
    o = np.array([pose[0], pose[1], AXLE_Z]) + R_wr @ T_RC[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d[:, None, :]
        t1, t2 = (lo[None] - o) * inv, (hi[None] - o) * inv
        tmin = np.fmax.reduce(np.fmin(t1, t2), axis=2)
        tmax = np.fmin.reduce(np.fmax(t1, t2), axis=2)
    hit = (tmax >= tmin) & (tmin > 0)
    t = np.where(hit, tmin, np.inf).min(axis=1)
    if floor:
        with np.errstate(divide="ignore"):
            tf = np.where(d[:, 2] < 0, -o[2] / d[:, 2], np.inf)
        t = np.minimum(t, tf)
    t[~np.isfinite(t)] = np.nan
    return t.reshape(K.height, K.width).astype(np.float32)


def cloud(pose, boxes=None, noise=None, stride=2):
    depth = render_depth(pose, room() if boxes is None else boxes)
    if noise is not None:
        depth = noise.apply(depth)
    return depth_to_points_robot(depth, K, T_RC, stride=stride)


def rel(a, b):
    """b in the frame of a."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    dth = (b[2] - a[2] + math.pi) % (2 * math.pi) - math.pi
    return np.array([c * dx + s * dy, -s * dx + c * dy, dth])


def test_synthetic_cloud_looks_right():
    pts = cloud((2.0, 4.0, 0.0))
    assert 2000 < len(pts) < 4000
    assert abs(pts[:, 2].min() + AXLE_Z) < 1e-6       # the floor, seen from the axle
    assert np.mean(np.abs(pts[:, 2] + AXLE_Z) < 1e-6) > 0.2


@pytest.mark.parametrize("noisy", [False, True])
def test_recovers_known_se2_motion(noisy):
    cfg = EstimationConfig()
    fe = IcpFrontEnd(cfg)
    noise = (DepthNoise(DepthNoiseConfig(), K, 1.0, np.random.default_rng(0), 0.3, 8.0)
             if noisy else None)
    a = np.array([2.0, 3.0, 0.3])
    true_delta = np.array([0.30, 0.03, 0.10])
    b = compose(a, true_delta)
    r0 = fe.register(cloud(a, noise=noise), np.zeros(3))
    assert not r0.ok and r0.reason == "first_frame"
    prior = true_delta + np.array([0.06, -0.04, 0.03])  # a poor odometry prior
    r1 = fe.register(cloud(b, noise=noise), prior)
    assert r1.ok, r1.reason
    assert np.linalg.norm(r1.delta[:2] - true_delta[:2]) < 0.03
    assert abs(r1.delta[2] - true_delta[2]) < 0.01
    assert np.allclose(r1.pose, true_delta, atol=0.03)  # ICP frame = pose at the start
    assert r1.cov.shape == (3, 3) and np.all(np.linalg.eigvalsh(r1.cov_delta) > 0)


def test_corridor_is_degenerate():
    cfg = EstimationConfig()
    fe = IcpFrontEnd(cfg)
    a = np.array([0.0, 0.0, 0.0])
    fe.register(cloud(a, corridor()), np.zeros(3))
    prior = np.array([0.25, 0.0, 0.0])
    r = fe.register(cloud(compose(a, prior), corridor()), prior)
    assert not r.ok and r.reason == "degenerate"
    assert r.ratio < cfg.degeneracy_ratio
    # along the corridor the front end follows the prior instead of sliding
    assert abs(fe.pose[0] - 0.25) < 1e-4


def test_room_is_not_degenerate():
    pts = IcpFrontEnd(EstimationConfig()).preprocess(cloud((5.0, 4.0, 0.7)))
    M = normal_scatter(pts[:, :2], 0.1, 8)
    w = np.linalg.eigvalsh(M)
    assert w[0] / w[1] > 0.1


def test_too_few_empty_nan_inputs_do_not_crash():
    fe = IcpFrontEnd(EstimationConfig())
    pts = cloud((2.0, 3.0, 0.0))
    assert fe.register(pts[:50], np.zeros(3)).reason == "too_few_points"
    assert fe.register(np.zeros((0, 3)), np.zeros(3)).ok is False
    assert fe.register(np.full((500, 3), np.nan), np.zeros(3)).ok is False
    assert fe.register(np.full((500, 3), np.inf), np.zeros(3)).ok is False
    assert fe.register(np.zeros((7,)), np.zeros(3)).ok is False  # malformed
    # skipped frames follow the prior
    fe.register(np.zeros((0, 3)), np.array([0.1, 0.0, 0.0]))
    assert abs(fe.pose[0] - 0.1) < 1e-9


def test_kiss_icp_exception_is_caught(monkeypatch):
    fe = IcpFrontEnd(EstimationConfig())
    fe.register(cloud((2.0, 3.0, 0.0)), np.zeros(3))  # first frame: builds the map

    def boom(*a, **k):
        raise RuntimeError("boom")
    monkeypatch.setattr(fe.icp.registration, "align_points_to_map", boom)
    r = fe.register(cloud((2.0, 3.0, 0.0)), np.array([0.1, 0.0, 0.0]))
    assert not r.ok and r.reason.startswith("icp_error")
    assert fe.pose == pytest.approx([0.1, 0.0, 0.0])

    def nan_pose(*a, **k):
        return np.full((4, 4), np.nan)
    monkeypatch.setattr(fe.icp.registration, "align_points_to_map", nan_pose)
    r = fe.register(cloud((2.0, 3.0, 0.0)), np.array([0.1, 0.0, 0.0]))
    assert not r.ok and r.reason.startswith("icp_error")
    assert fe.pose == pytest.approx([0.2, 0.0, 0.0])


def test_result_far_from_the_prior_is_refused():
    """A registration many sigmas from a confident prior is refused and the frame follows the
    prior (and is mapped there)."""
    fe = IcpFrontEnd(EstimationConfig())
    a = np.array([2.0, 3.0, 0.3])
    true_delta = np.array([0.30, 0.03, 0.10])
    fe.register(cloud(a), np.zeros(3))
    prior = true_delta + np.array([0.0, 0.0, 0.05])   # 50 mrad off, claimed good to 1 mrad
    r = fe.register(cloud(compose(a, true_delta)), prior, np.diag([1e-6, 1e-6, 1e-6]))
    assert not r.ok and r.reason == "disagrees_with_prior"
    assert fe.pose == pytest.approx(prior)


def _drive(cfg, frames, odom_bias, boxes=None):
    """Drive the room loop at 10 Hz odometry / 2 Hz camera; the odometry turns a little too
    much every tick (systematic error)."""
    P = ellipse_poses(5 * frames, 0.05)
    loc = Localizer(cfg, pose0=P[0])
    Q = np.diag([1e-5, 1e-5, 2e-5])  # honest about the bias: 4.5 mrad per tick
    for k in range(1, len(P)):
        loc.odom_tick(rel(P[k - 1], P[k]) + np.array([0.0, 0.0, odom_bias]), Q)
        if k % 5 == 0:
            loc.camera_frame(cloud(P[k], boxes))
    return loc, P[-1]


def test_localizer_corrects_odometry_drift():
    loc, true = _drive(EstimationConfig(), 12, odom_bias=0.004)
    c = loc.counters
    assert c.frames == 12 and c.accepted >= 9, c
    err_odom = np.linalg.norm(loc.pose_odom[:2] - true[:2])
    err_ekf = np.linalg.norm(loc.pose_ekf[:2] - true[:2])
    assert err_odom > 0.2
    # The filter has no bias state: part of the bias stays, but most is corrected.
    assert err_ekf < 0.6 * err_odom
    assert abs(loc.pose_ekf[2] - true[2]) < 0.1 < abs(loc.pose_odom[2] - true[2])
    # KISS-ICP alone drifts too (it under-rotates about 1% on noisy turns), less than odometry
    assert np.linalg.norm(loc.pose_icp[:2] - true[:2]) < min(0.15, 0.6 * err_odom)


@pytest.mark.parametrize("mode", ["relative", "absolute"])
def test_localizer_modes_track_the_loop(mode):
    loc, true = _drive(EstimationConfig(icp_update=mode), 8, odom_bias=0.004)
    assert loc.counters.accepted >= 6
    assert np.linalg.norm(loc.pose_ekf[:2] - true[:2]) < 0.1
    err_odom = np.linalg.norm(loc.pose_odom[:2] - true[:2])
    assert np.linalg.norm(loc.pose_ekf[:2] - true[:2]) < err_odom


def test_localizer_counts_degenerate_frames_in_corridor():
    P = np.array([[0.25 * k, 0.0, 0.0] for k in range(6)])
    loc = Localizer(EstimationConfig(), pose0=P[0])
    for k in range(1, len(P)):
        loc.odom_tick(rel(P[k - 1], P[k]), np.diag([1e-5, 1e-5, 1e-6]))
        loc.camera_frame(cloud(P[k], corridor()))
    assert loc.counters.degenerate >= 4 and loc.counters.accepted == 0
    assert np.allclose(loc.pose_ekf, P[-1], atol=1e-6)  # odometry alone, here exact


def test_localizer_without_icp_is_dead_reckoning():
    loc = Localizer(EstimationConfig(icp_enabled=False), pose0=(1.0, 2.0, 0.3))
    for _ in range(10):
        loc.odom_tick((0.1, 0.0, 0.05), np.diag([1e-4, 1e-4, 1e-4]))
    assert loc.camera_frame(cloud((1.0, 2.0, 0.3))) is None
    assert np.allclose(loc.pose_ekf, loc.pose_odom)
    assert loc.cov[0, 0] > 1e-4


def test_manhattan_angle_of_rotated_room():
    """Walls along axes rotated by -0.2 rad: the dominant direction is -0.2 modulo 90 degrees,
    also with a slanted wall beside them (trimmed away); a blob of random points has none."""
    from testbed.estimation.icp import surface_normals
    from testbed.estimation.manhattan import manhattan_angle, wall_manhattan

    rng = np.random.default_rng(0)
    t = rng.uniform(-3, 3, 2000)
    walls = np.concatenate([np.c_[t[:1000], np.full(1000, 2.0)], np.c_[np.full(1000, -1.5), t[1000:]]])
    c, s = np.cos(-0.2), np.sin(-0.2)
    pts = walls @ np.array([[c, s], [-s, c]]) + rng.normal(0, 0.005, walls.shape)
    phi, strength = manhattan_angle(*surface_normals(pts, 0.05, 8))
    assert phi == pytest.approx(-0.2, abs=0.01) and strength > 0.9
    u = rng.uniform(0, 1.5, 300)
    slant = np.c_[1.0 + u * np.cos(0.5), -1.0 + u * np.sin(0.5)] + rng.normal(0, 0.005, (300, 2))
    found = surface_normals(np.concatenate([pts, slant]), 0.05, 8)
    assert abs(manhattan_angle(*found)[0] + 0.2) > 0.01          # the plain mean is pulled
    phi, strength, pieces = wall_manhattan(*found)
    assert phi == pytest.approx(-0.2, abs=0.005) and pieces > 100
    blob = rng.uniform(-3, 3, (2000, 2))
    assert manhattan_angle(*surface_normals(blob, 0.05, 8))[1] < 0.5


VIEW = (3.0, 2.0, 0.1)   # a view of the room() with plenty of wall pieces (about 50)


def test_heading_measurement_removes_a_heading_error():
    """The filter believes its heading is 0.05 rad more than the true one, with a variance
    that admits it: the Manhattan heading pulls it back (and does nothing when off)."""
    for on in (True, False):
        cfg = EstimationConfig(manhattan_heading=on)
        loc = Localizer(cfg, pose0=(3.0, 2.0, 0.15), cov0=np.diag([1e-4, 1e-4, 0.003]))
        for _ in range(3):
            loc.odom_tick(np.zeros(3), np.diag([1e-6, 1e-6, 1e-6]))
            loc.camera_frame(cloud(VIEW))
        assert (abs(loc.pose_ekf[2] - VIEW[2]) < 0.01) == on


def test_confirmed_heading_error_is_corrected_despite_a_confident_filter():
    """A 0.25 rad heading error the filter is sure it does not have (a shove): its gate
    refuses each Manhattan measurement, but manhattan_confirm_frames of them in a row that
    agree widen its heading variance, and the error is removed."""
    cfg = EstimationConfig()
    n = cfg.manhattan_confirm_frames
    loc = Localizer(cfg, pose0=(3.0, 2.0, VIEW[2] + 0.25), cov0=np.diag([1e-6, 1e-6, 1e-6]))
    errors = []
    for _ in range(n + 1):
        loc.odom_tick(np.zeros(3), np.diag([1e-8, 1e-8, 1e-8]))
        loc.camera_frame(cloud(VIEW))
        errors.append(loc.pose_ekf[2] - VIEW[2])
    assert all(e == pytest.approx(0.25, abs=0.02) for e in errors[:n - 1])
    assert abs(errors[-1]) < 0.01


def _heading_filter(yaw=0.0, var=1e-6):
    from testbed.estimation.ekf import PoseEKF
    from testbed.estimation.manhattan import ManhattanHeading

    return PoseEKF((0.0, 0.0, yaw), np.diag([1e-6, 1e-6, var])), ManhattanHeading(EstimationConfig())


def test_manhattan_refuses_weak_few_or_inconsistent_frames():
    """Weak agreement or too few wall pieces: no measurement. Refused frames that disagree
    with each other never override a confident filter."""
    ekf, mh = _heading_filter()
    cfg = mh.cfg
    assert not mh.update(ekf, (0.01, cfg.manhattan_min_strength - 0.01, 100))
    assert not mh.update(ekf, (0.01, 0.99, cfg.manhattan_min_pieces - 1))
    assert mh.update(ekf, (0.01, 0.99, 100))                    # within the gate: taken
    for k in range(4 * cfg.manhattan_confirm_frames):
        assert not mh.update(ekf, (0.2 if k % 2 else -0.2, 0.99, 100))
    assert abs(ekf.pose[2]) < 0.02


def test_manhattan_innovation_is_modulo_90_degrees():
    """Seen from heading 1.6 rad (just past 90 degrees), a wall direction of -0.05 in the robot
    frame means the heading is pi/2 + 0.05: the correction is 0.02, not a quarter turn."""
    ekf, mh = _heading_filter(yaw=1.6, var=1e-2)
    assert mh.update(ekf, (-0.05, 0.99, 100))
    assert ekf.pose[2] == pytest.approx(math.pi / 2 + 0.05, abs=0.005)


def test_turning_adds_heading_variance_per_radian():
    # the gyro's scale error is systematic: a full turn in place leaves heading_turn_std^2 * 2 pi
    # of heading variance, however many ticks the turn took
    Q = np.diag([1e-8, 1e-8, 1e-10])
    for ticks in (10, 40):
        base = Localizer(EstimationConfig(icp_enabled=False, odom_cov_inflation=1.0, heading_turn_std=0.0))
        turn = Localizer(EstimationConfig(icp_enabled=False, odom_cov_inflation=1.0, heading_turn_std=0.005))
        for _ in range(ticks):
            base.odom_tick((0.0, 0.0, 2 * np.pi / ticks), Q)
            turn.odom_tick((0.0, 0.0, 2 * np.pi / ticks), Q)
        extra = turn.cov[2, 2] - base.cov[2, 2]
        assert abs(extra - 0.005 ** 2 * 2 * np.pi) < 1e-9


def test_first_in_each_cell_is_numpys_unique_along_rows():
    from testbed.estimation.icp import first_in_each_cell

    rng = np.random.default_rng(3)
    for n, span in ((2500, 40), (50, 3), (1, 5)):
        keys = rng.integers(-span, span, (n, 2)).astype(np.int64)
        assert np.array_equal(first_in_each_cell(keys), np.unique(keys, axis=0, return_index=True)[1])
    assert len(first_in_each_cell(np.zeros((0, 2), np.int64))) == 0
