"""The cheaper forms of per-frame sensing helpers agree bit for bit with their plain forms."""
from types import SimpleNamespace

import numpy as np

from testbed.geometry import se2_matrix
from testbed.sensing import RealisticSensing
from testbed.sensors.camera_model import Intrinsics, T_robot_camera, pixel_grid
from testbed.sensors.floor_plane import _cross, floor_levelling

K = Intrinsics.from_fov(128, 96, 80.0)
T_RC = T_robot_camera(0.22, 0.32)
RADIUS = 0.2


def plain_teammate_pixels(depth, pose, mates):
    """Every pixel tested against every teammate, over the whole image."""
    xn, yn = pixel_grid(K)
    ok = np.isfinite(depth)
    d = np.where(ok, depth, 0.0)
    pts = np.stack([xn * d, yn * d, d], axis=-1)
    T = se2_matrix(*pose) @ T_RC
    pts = pts @ T[:3, :3].T + T[:3, 3]
    mask = np.zeros(depth.shape, bool)
    for mx, my in mates:
        mask |= ok & (np.hypot(pts[..., 0] - mx, pts[..., 1] - my) < RADIUS + 0.2)
    return mask


def sensing():
    s = object.__new__(RealisticSensing)   # only the camera model and the robot radius are used
    s.K, s.T_robot_cam = K, T_RC
    s.cfg = SimpleNamespace(robot=SimpleNamespace(radius=RADIUS))
    return s


def agent_with(mates):
    know = SimpleNamespace(teammates={j + 1: SimpleNamespace(xy=xy) for j, xy in enumerate(mates)})
    return SimpleNamespace(id=0, silent=lambda m: False, know=know)


def test_teammate_pixels_match_the_plain_form():
    rng = np.random.default_rng(3)
    pose = (2.0, 1.0, 0.4)
    for trial in range(20):
        depth = rng.uniform(0.3, 4.0, (K.height, K.width))
        depth[rng.random(depth.shape) < 0.2] = np.nan
        # teammates in view (some on a seen point), beside the view and far away
        T = se2_matrix(*pose) @ T_RC
        seen = np.array([1.5, 0.0, 1.5]) @ T[:3, :3].T + T[:3, 3]
        mates = [tuple(seen[:2]), (pose[0] + rng.normal(0, 2), pose[1] + rng.normal(0, 2)),
                 (40.0, -30.0), (pose[0] - 1.0, pose[1])]
        got = sensing()._teammate_pixels(depth, pose, agent_with(mates))
        assert np.array_equal(got, plain_teammate_pixels(depth, pose, mates))
    assert got.any()


def test_teammate_pixels_with_no_valid_depth_or_no_teammates():
    depth = np.full((K.height, K.width), np.nan)
    assert not sensing()._teammate_pixels(depth, (0.0, 0.0, 0.0), agent_with([(1.0, 0.0)])).any()
    assert not sensing()._teammate_pixels(depth * 0 + 1.0, (0.0, 0.0, 0.0), agent_with([])).any()


def test_row_cross_product_is_numpys():
    rng = np.random.default_rng(0)
    u, w = rng.normal(size=(40, 3)), rng.normal(size=(40, 3))
    assert np.array_equal(_cross(u, w), np.cross(u, w))


def test_floor_levelling_lays_a_tilted_floor_flat():
    rng = np.random.default_rng(1)
    xy = rng.uniform([0.3, -1.5], [4.0, 1.5], (3000, 2))
    z = 0.02 * xy[:, 0] - 0.01 * xy[:, 1] + 0.03 + rng.normal(0, 0.003, len(xy))
    R, dz = floor_levelling(np.column_stack([xy, z]))
    level = np.column_stack([xy, z]) @ R.T
    assert abs(np.mean(level[:, 2] - dz)) < 2e-3 and np.std(level[:, 2]) < 5e-3
