"""Ground-truth edges and the bird's-eye edge mask, on a small real PyBullet render."""
import math

import numpy as np
import pybullet as p
import pytest

from testbed.perception.edges import (ORIGIN_SNAP, bev_cells_to_world, bev_origin, canny_edges,
                                      edge_bev, gt_edges)
from testbed.sensors.camera import RgbdCamera
from testbed.sensors.camera_model import Intrinsics
from testbed.sensors.settings import CameraConfig
from testbed.sim.world import FLOOR_COLOUR, KIND_COLOURS

CAM_X, CAM_Z = 0.22, 0.4
CELL = 0.05
# (centre, half extents, yaw) of the obstacles: A is seen face-on, B turned so that two
# faces and the crease between them show
BOXES = {"A": ((2.5, 0.0, 0.4), (0.3, 0.3, 0.4), 0.0),
         "B": ((3.0, -0.8, 0.25), (0.25, 0.25, 0.25), math.pi / 4)}


def _box(c, centre, half, rgba, yaw=0.0):
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=c)
    return p.createMultiBody(0, -1, vis, basePosition=centre,
                             baseOrientation=p.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=c)


def _render(cam, pose):
    x, y, th = pose
    R = np.array([[math.cos(th), -math.sin(th), 0], [math.sin(th), math.cos(th), 0], [0, 0, 1]])
    eye = np.array([x, y, 0.0]) + R @ np.array([CAM_X, 0.0, 0.0])
    eye[2] = CAM_Z
    return cam.render(eye, R, 0.0)


@pytest.fixture(scope="module")
def scene():
    c = p.connect(p.DIRECT)
    ids = {"floor": _box(c, (5, 0, -0.05), (10, 10, 0.05), FLOOR_COLOUR)}
    for k, (centre, half, yaw) in BOXES.items():
        ids[k] = _box(c, centre, half, KIND_COLOURS["shelf"], yaw)
    ids["plate"] = _box(c, (1.6, -0.2, 0.002), (0.3, 0.3, 0.002), (0.2, 0.8, 0.3, 1))  # depot-like
    cam = RgbdCamera(CameraConfig(), c)
    frame = _render(cam, (0.0, 0.0, 0.0))
    yield cam, frame, ids
    p.disconnect(c)


def _footprint(name):
    """Corners (4x2) of a box's footprint."""
    (cx, cy, _), (hx, hy, _), yaw = BOXES[name]
    R = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    return np.array([cx, cy]) + np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]) @ R.T


def _dist_to_outline(xy, corners):
    """Distance of points to the closed polygon's boundary."""
    d = np.full(len(xy), np.inf)
    for a, b in zip(corners, np.roll(corners, -1, axis=0)):
        t = np.clip(((xy - a) @ (b - a)) / ((b - a) @ (b - a)), 0, 1)
        d = np.minimum(d, np.linalg.norm(xy - (a + t[:, None] * (b - a)), axis=1))
    return d


def _near(mask, px, r=1):
    """Whether each (row, col) pixel has a set mask pixel within r (Chebyshev)."""
    pad = np.pad(mask, r)
    return np.array([pad[v:v + 2 * r + 1, u:u + 2 * r + 1].any() for v, u in px])


# ---------------------------------------------------------------- gt_edges

def test_gt_edges_follow_box_outlines(scene):
    cam, f, ids = scene
    e = gt_edges(f.seg, f.depth, cam.K)
    for k in BOXES:
        region = f.seg == ids[k]
        assert region.sum() > 50
        pad = np.pad(region, 1)
        rim = region & ~(pad[:-2, 1:-1] & pad[2:, 1:-1] & pad[1:-1, :-2] & pad[1:-1, 2:])
        assert _near(e, np.argwhere(rim)).mean() > 0.97
    # the turned box shows two faces: a crease inside its region, away from its rim
    inner = f.seg == ids["B"]
    for _ in range(2):
        pad = np.pad(inner, 1)
        inner = inner & pad[:-2, 1:-1] & pad[2:, 1:-1] & pad[1:-1, :-2] & pad[1:-1, 2:]
    assert e[inner].sum() >= 5
    # box A shows one flat face: nothing deep inside it
    inner_a = f.seg == ids["A"]
    for _ in range(3):
        pad = np.pad(inner_a, 1)
        inner_a = inner_a & pad[:-2, 1:-1] & pad[2:, 1:-1] & pad[1:-1, :-2] & pad[1:-1, 2:]
    assert e[inner_a].sum() == 0


def test_gt_edges_are_thin(scene):
    cam, f, _ = scene
    e = gt_edges(f.seg, f.depth, cam.K)
    blocks = e[:-1, :-1] & e[1:, :-1] & e[:-1, 1:] & e[1:, 1:]
    assert blocks.sum() <= 0.02 * e.sum()


def test_grazing_floor_and_tilted_plane_have_no_edges():
    K = Intrinsics.from_fov(128, 96, 80.0)
    xn, yn = np.meshgrid((np.arange(128) - K.cx) / K.fx, (np.arange(96) - K.cy) / K.fy)
    # floor 0.4 m below the camera: depth = h / yn below the horizon, far steps are large
    floor = np.where(yn > 0.02, 0.4 / np.maximum(yn, 1e-6), np.nan).astype(np.float32)
    seg = np.zeros((96, 128), np.int32)
    assert not gt_edges(seg, floor, K)[np.isfinite(floor)][128:].any()
    # a wall turned 60 degrees away: depth along x varies smoothly
    tilted = (2.0 / (1.0 + math.tan(math.radians(60)) * xn * 0.5)).astype(np.float32)
    assert not gt_edges(seg, tilted, K).any()


def test_gt_edges_depth_jump_and_crease_without_label_change():
    K = Intrinsics.from_fov(64, 48, 80.0)
    seg = np.zeros((48, 64), np.int32)
    step = np.full((48, 64), 4.0, np.float32)
    step[:, :30] = 2.0                              # near plane occludes a far one
    e = gt_edges(seg, step, K)
    assert e[:, 29].all() and e.sum() == 48         # one column, on the near side
    # a concave 90-degree corner 3 m ahead (walls z = 3 - |x|), seen from its axis, its
    # apex between columns 31 and 32 (on a pixel, that pixel's two slopes meet at one point)
    xn = (np.arange(64) - 31.5) / K.fx
    z = np.where(xn < 0, 3.0 / (1 - xn), 3.0 / (1 + xn)).astype(np.float32)
    corner = np.tile(z, (48, 1))
    e = gt_edges(seg, corner, K)
    cols = np.unique(np.nonzero(e)[1])
    assert len(cols) == 1 and abs(cols[0] - 31.5) <= 1
    assert not gt_edges(seg, corner, K, crease_deg=95).any()


# ---------------------------------------------------------------- edge_bev

def test_bev_of_gt_edges_lies_on_box_outlines(scene):
    cam, f, ids = scene
    e = gt_edges(f.seg, f.depth, cam.K).astype(np.float32)
    pose = (0.0, 0.0, 0.0)
    mask, origin = edge_bev(e, f.depth, cam.K, pose, CAM_X, CAM_Z, 0.5)
    assert mask.shape == (256, 256) and mask.dtype == bool
    xy = bev_cells_to_world(mask, origin, CELL)
    assert len(xy) > 20
    d = np.min([_dist_to_outline(xy, _footprint(k)) for k in BOXES], axis=0)
    assert d.max() <= 2 * CELL + 1e-9              # every cell on a true outline
    # and the visible front edge of box A is covered
    front = np.stack([np.full(20, 2.2), np.linspace(-0.25, 0.25, 20)], axis=1)
    gap = np.min(np.linalg.norm(front[:, None] - xy[None], axis=2), axis=1)
    assert (gap <= 2 * CELL).mean() >= 0.9


def test_bev_drops_floor_texture_edges(scene):
    cam, f, ids = scene
    # Canny fires on the depot-like plate's outline, which lies on the floor
    canny = canny_edges(f.rgb, 50, 150)
    assert canny.dtype == np.float32 and set(np.unique(canny)) <= {0.0, 1.0}
    plate = f.seg == ids["plate"]
    assert canny[plate].sum() > 5
    mask, origin = edge_bev(canny, f.depth, cam.K, (0.0, 0.0, 0.0), CAM_X, CAM_Z, 0.5)
    xy = bev_cells_to_world(mask, origin, CELL)
    in_plate = (np.abs(xy[:, 0] - 1.6) < 0.25) & (np.abs(xy[:, 1] + 0.2) < 0.25)
    assert not in_plate.any()
    # every pixel marked: only obstacle-height points survive, never the open floor
    everything, origin = edge_bev(np.ones_like(f.depth), f.depth, cam.K, (0.0, 0.0, 0.0),
                                  CAM_X, CAM_Z, 0.5)
    xy = bev_cells_to_world(everything, origin, CELL)
    d = np.min([_dist_to_outline(xy, _footprint(k)) for k in BOXES], axis=0)
    assert np.median(d) < CELL and (np.abs(xy[:, 0] - 1.6) > 0.25).all()


def test_bev_moves_with_the_pose_estimate(scene):
    cam, f, _ = scene
    e = gt_edges(f.seg, f.depth, cam.K).astype(np.float32)
    m_true, o_true = edge_bev(e, f.depth, cam.K, (0.0, 0.0, 0.0), CAM_X, CAM_Z, 0.5)
    est = (0.6, -0.4, 0.2)                         # the robot believes it is here
    m_est, o_est = edge_bev(e, f.depth, cam.K, est, CAM_X, CAM_Z, 0.5)
    xy_true = bev_cells_to_world(m_true, o_true, CELL)
    xy_est = bev_cells_to_world(m_est, o_est, CELL)
    c, s = math.cos(est[2]), math.sin(est[2])
    expected = xy_true @ np.array([[c, -s], [s, c]]).T + est[:2]
    gap = np.min(np.linalg.norm(xy_est[:, None] - expected[None], axis=2), axis=1)
    assert np.median(gap) <= CELL and gap.max() <= 2 * CELL
    gap_unmoved = np.min(np.linalg.norm(xy_est[:, None] - xy_true[None], axis=2), axis=1)
    assert np.median(gap_unmoved) > 0.3


def test_bev_origin_is_snapped_and_shared():
    snap = ORIGIN_SNAP * CELL
    for xy in [(0.0, 0.0), (0.13, -0.07), (12.31, 4.56), (-3.3, 7.9)]:
        x0, y0 = bev_origin(xy, 256, CELL)
        for v, c in ((x0, xy[0]), (y0, xy[1])):
            assert abs(v / snap - round(v / snap)) < 1e-9
            assert abs(v - (c - 128 * CELL)) <= snap / 2 + 1e-9
    assert bev_origin((0.0, 0.0)) == bev_origin((0.13, -0.07))


def test_bev_cells_round_trip():
    mask = np.zeros((16, 16), bool)
    mask[3, 5] = mask[10, 0] = True
    xy = bev_cells_to_world(mask, (1.0, -2.0), 0.1)
    assert np.allclose(sorted(xy.tolist()), [[1.35, -1.45], [2.05, -1.95]])
    assert bev_cells_to_world(np.zeros((4, 4), bool), (0, 0), 0.1).shape == (0, 2)


def test_bev_levelled_on_the_floor_keeps_a_pitched_floor_out():
    # A camera pitched 2 degrees down (a base tipped by its load), every pixel an edge: read
    # with a level camera the far floor climbs over z_min; levelled on the floor the frame
    # shows (the anchors' fit), only the wall is left.
    from testbed.perception.anchors import SparseAnchors

    c = p.connect(p.DIRECT)
    _box(c, (5, 0, -0.05), (10, 10, 0.05), FLOOR_COLOUR)
    _box(c, (6.1, 0.0, 1.25), (0.1, 5.0, 1.25), KIND_COLOURS["shelf"])   # its face at x = 6
    cam = RgbdCamera(CameraConfig(), c)
    a = math.radians(2.0)
    R = np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]])
    f = cam.render(np.array([CAM_X, 0.0, CAM_Z]), R, 0.0)
    p.disconnect(c)
    every = np.ones_like(f.depth)
    level = SparseAnchors().levelling(f.depth, cam.K, CAM_X, CAM_Z, stride=2)
    assert level is not None
    for levelling, floor_cells in ((None, True), (level, False)):
        mask, origin = edge_bev(every, f.depth, cam.K, (0.0, 0.0, 0.0), CAM_X, CAM_Z, 0.5,
                                levelling=levelling)
        xy = bev_cells_to_world(mask, origin, CELL)
        assert len(xy) > 20
        assert (xy[:, 0] < 5.8).any() == floor_cells
