"""Sparse 3D anchors from depth, on a small real PyBullet render."""
import math

import numpy as np
import pybullet as p
import pytest

from testbed.perception.anchors import SparseAnchors, surface_distance
from testbed.sensors.camera import RgbdCamera
from testbed.sensors.camera_model import T_robot_camera, depth_to_points_robot
from testbed.sensors.settings import CameraConfig
from testbed.sim.world import FLOOR_COLOUR, KIND_COLOURS

CAM_X, CAM_Z = 0.22, 0.4
POSE = (0.0, 0.0, 0.0)
# axis-aligned obstacles (xmin, ymin, zmin, xmax, ymax, zmax): two shelves and a back wall
BOXES = [(2.0, 0.3, 0.0, 2.6, 1.2, 1.0), (2.5, -1.4, 0.0, 3.0, -0.6, 0.5),
         (5.0, -5.0, 0.0, 5.2, 5.0, 2.5)]


def _render(boxes, eye, R, floor: bool = True):
    """(K, depth) of one noiseless frame from eye (world) with base rotation R, over the
    floor (when floor) and the axis-aligned boxes, all grey shelves."""
    c = p.connect(p.DIRECT)
    shapes = [((5, 0, -0.05), (10, 10, 0.05), FLOOR_COLOUR)] if floor else []
    for b in boxes:
        lo, hi = np.array(b[:3]), np.array(b[3:])
        shapes.append(((lo + hi) / 2, (hi - lo) / 2, KIND_COLOURS["shelf"]))
    for centre, half, rgba in shapes:
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=list(half), rgbaColor=rgba, physicsClientId=c)
        p.createMultiBody(0, -1, vis, basePosition=list(centre), physicsClientId=c)
    cam = RgbdCamera(CameraConfig(), c)
    f = cam.render(np.asarray(eye, float), R, 0.0)
    p.disconnect(c)
    return cam.K, f.depth


@pytest.fixture(scope="module")
def frame():
    return _render(BOXES, (POSE[0] + CAM_X, POSE[1], CAM_Z), np.eye(3))


def _render_pitched(pitch_rad: float):
    """A camera pitched down by pitch_rad (a base tipped by its load) over a long, bare floor
    with one far wall, and that wall's box."""
    wall = (7.5, -5.0, 0.0, 7.7, 5.0, 2.5)
    ca, sa = math.cos(pitch_rad), math.sin(pitch_rad)
    R = np.array([[ca, 0.0, sa], [0.0, 1.0, 0.0], [-sa, 0.0, ca]])   # +x tipped down
    return _render([wall], (CAM_X, 0.0, CAM_Z), R), wall


def test_a_pitched_camera_puts_no_anchors_on_the_floor():
    # Read with a level camera, the floor 6 m ahead of a camera pitched 2 degrees down
    # climbs 0.2 m: over the floor cut, in rows that registrations take for walls.
    frame, wall = _render_pitched(math.radians(2.0))
    pts, _ = _extract(SparseAnchors(), frame)
    assert len(pts) > 50
    off_wall = surface_distance(pts, [wall]) > 0.15
    assert off_wall.sum() <= 0.02 * len(pts)


def _extract(anchors, frame, pose=POSE, depth=None):
    K, d = frame
    return anchors.extract(d if depth is None else depth, K, pose, CAM_X, CAM_Z)


def test_anchors_lie_on_true_surfaces(frame):
    pts, conf = _extract(SparseAnchors(), frame)
    assert pts.dtype == np.float64 and pts.shape[1] == 3 and len(pts) == len(conf)
    assert 200 < len(pts) <= 1200
    assert np.median(surface_distance(pts, BOXES)) < 0.05
    assert ((conf >= 0) & (conf <= 1)).all()
    # floor, ceiling and range limits
    assert (pts[:, 2] > 0.05).all() and (pts[:, 2] < 2.0).all()
    eye = np.array([CAM_X, 0.0, CAM_Z])
    assert (np.linalg.norm(pts - eye, axis=1) <= 8.0 + 0.1).all()


def test_budget_is_exact_when_exceeded_and_never_more(frame):
    full, _ = _extract(SparseAnchors(voxel_m=0.05, budget=10 ** 6), frame)
    assert len(full) > 1500                         # the cloud is large at 5 cm voxels
    for budget in (1, 300, 1200):
        pts, conf = _extract(SparseAnchors(voxel_m=0.05, budget=budget), frame)
        assert len(pts) == budget == len(conf)
    pts, _ = _extract(SparseAnchors(voxel_m=0.05, budget=len(full) + 5), frame)
    assert len(pts) == len(full)                    # fewer available: all of them, no padding


def test_budget_keeps_spatial_coverage(frame):
    """A tight budget thins everywhere rather than dropping the far wall."""
    full, _ = _extract(SparseAnchors(voxel_m=0.05, budget=10 ** 6), frame)
    few, _ = _extract(SparseAnchors(voxel_m=0.05, budget=len(full) // 4), frame)
    on_wall = lambda q: (q[:, 0] > 4.9).mean()  # noqa: E731
    assert on_wall(few) > 0.5 * on_wall(full)


def test_extract_is_deterministic(frame):
    a = _extract(SparseAnchors(voxel_m=0.05, budget=700), frame)
    b = _extract(SparseAnchors(voxel_m=0.05, budget=700), frame)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_confidence_falls_with_range(frame):
    pts, conf = _extract(SparseAnchors(budget=10 ** 6), frame)
    r = np.linalg.norm(pts - np.array([CAM_X, 0.0, CAM_Z]), axis=1)
    assert np.corrcoef(r, conf)[0, 1] < -0.5
    assert conf[r < 3].mean() > conf[r > 4].mean()


def test_outliers_are_removed(frame):
    K, depth = frame
    rng = np.random.default_rng(0)
    noisy = depth.copy()
    v, u = rng.integers(0, 40, 30), rng.integers(0, 128, 30)   # flying pixels in mid-air
    noisy[v, u] = rng.uniform(0.8, 1.8, 30)
    pts, _ = _extract(SparseAnchors(budget=10 ** 6), frame, depth=noisy)
    far = surface_distance(pts, BOXES) > 0.3
    assert far.sum() <= 3


def test_anchors_follow_the_pose_estimate(frame):
    base, _ = _extract(SparseAnchors(budget=10 ** 6), frame)
    est = (1.0, -0.5, math.pi / 2)
    moved, _ = _extract(SparseAnchors(budget=10 ** 6), frame, pose=est)
    c, s = math.cos(est[2]), math.sin(est[2])
    expected = base[:, :2] @ np.array([[c, -s], [s, c]]).T + est[:2]
    assert np.allclose(moved[:, :2].mean(0), expected.mean(0), atol=0.05)
    assert abs(len(moved) - len(base)) <= 0.05 * len(base)


def test_empty_and_all_invalid_depth(frame):
    K, depth = frame
    pts, conf = SparseAnchors().extract(np.full_like(depth, np.nan), K, POSE, CAM_X, CAM_Z)
    assert pts.shape == (0, 3) and conf.shape == (0,)


def test_stride_subsamples(frame):
    full, _ = _extract(SparseAnchors(budget=10 ** 6), frame)
    K, depth = frame
    pts, conf = SparseAnchors(budget=10 ** 6).extract(depth, K, POSE, CAM_X, CAM_Z, stride=2)
    # far surfaces are sampled more sparsely than the voxel size at stride 2: fewer anchors
    assert 0.3 * len(full) < len(pts) < len(full)
    assert np.median(surface_distance(pts, BOXES)) < 0.05


def test_surface_distance():
    boxes = [(0, 0, 0, 1, 1, 1)]
    pts = np.array([[0.5, 0.5, 1.2], [0.5, 0.5, 0.9], [2.0, 0.5, 0.5], [1.3, 1.4, 0.5],
                    [0.5, 0.5, 0.0]])
    d = surface_distance(pts, boxes)
    assert np.allclose(d, [0.2, 0.1, 1.0, 0.5, 0.0])
    # a point hovering above the open floor is far from every box, unless the floor counts
    assert surface_distance([[5, 5, 0.02]], boxes)[0] > 4
    assert surface_distance([[5, 5, 0.02]], boxes, include_floor=True)[0] == pytest.approx(0.02)


CORRIDOR = [(0.5, 0.8, 0.0, 8.0, 1.0, 1.0), (0.5, -1.0, 0.0, 8.0, -0.8, 1.0)]


def _corridor_cloud(yaw: float = 0.0) -> np.ndarray:
    """Noiseless robot-frame cloud of a corridor (walls along x, no floor), the robot at the
    origin turned by yaw."""
    R = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    K, depth = _render(CORRIDOR, R @ np.array([CAM_X, 0.0, 0.0]) + [0.0, 0.0, CAM_Z], R, floor=False)
    return depth_to_points_robot(depth, K, T_robot_camera(CAM_X, CAM_Z))


def test_noiseless_depth_back_projects_onto_the_true_surfaces():
    # The corridor's side walls run along the view, where a principal point half a pixel
    # off (it was, in cx) turns every ray by 8.7 mrad and puts the walls 1-4 cm off.
    pts = _corridor_cloud()
    assert len(pts) > 1000
    d = surface_distance(pts, CORRIDOR)
    assert np.median(d) < 0.002 and np.percentile(d, 90) < 0.005


def test_manhattan_heading_of_a_rendered_corridor_is_unbiased():
    # the half-pixel cx had turned the walls' measured direction by about 0.5 deg
    from testbed.estimation.icp import surface_normals
    from testbed.estimation.manhattan import quarter_wrap, wall_manhattan
    yaw = math.radians(10.0)
    pts = _corridor_cloud(yaw)
    phi, strength, pieces = wall_manhattan(*surface_normals(pts[:, :2], 0.1, 8))
    assert pieces >= 40 and strength > 0.9
    assert abs(math.degrees(quarter_wrap(phi + yaw))) < 0.2
