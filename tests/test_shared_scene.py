"""Shared scene: voxel anchor fusion, the edge layer and cross-robot frame alignment."""
import numpy as np
import pytest

from testbed.config import Box
from testbed.geometry import apply_se2, se2, se2_params
from testbed.scene.settings import SceneConfig
from testbed.scene.shared_scene import FrameAligner, SharedScene
from testbed.scoring.quality import anchor_error_m
from testbed.sim.layout import Layout, box_rect

SIZE = (30.0, 20.0)


# ---------------------------------------------------------------------- a synthetic warehouse

def warehouse() -> Layout:
    boxes = [Box(x=x0 + 3.0, y=y, sx=6.0, sy=0.9, height=2.0, kind="shelf")
             for y in (4.0, 7.6, 11.2, 14.8) for x0 in (6.0, 14.0, 22.0)]
    boxes += [Box(x=x, y=y, sx=0.4, sy=0.4, height=2.5, kind="pillar")
              for x, y in [(3.0, 9.0), (13.0, 17.5), (20.5, 2.0), (27.5, 9.5)]]
    return Layout(size=SIZE, depot=(0.5, 0.5, 3.5, 3.5), boxes=boxes,
                  footprints=[box_rect(b) for b in boxes], targets=[])


def surface_points(layout: Layout, step: float = 0.1) -> np.ndarray:
    """Points on the vertical faces of every box and on the inner faces of the walls,
    plus the shelf tops: a dense stand-in for what depth cameras see."""
    w, h = layout.size
    rects = [(r, b.height) for r, b in zip(layout.footprints, layout.boxes)] + [((0, 0, w, h), 2.5)]
    out = []
    for (x0, y0, x1, y1), height in rects:
        zs = np.arange(0.15, min(height, 1.8), 0.15)
        for (ax, ay), (bx, by) in [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)),
                                   ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))]:
            s = np.linspace(0, 1, max(int(np.hypot(bx - ax, by - ay) / step), 2))
            xy = np.column_stack([ax + s * (bx - ax), ay + s * (by - ay)])
            out.append(np.column_stack([np.repeat(xy, len(zs), 0), np.tile(zs, len(xy))]))
        if height < 2.5:   # a shelf top: horizontal, must not disturb the planar fit
            gx, gy = np.meshgrid(np.arange(x0, x1, 0.2), np.arange(y0, y1, 0.2))
            out.append(np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, height)]))
    return np.concatenate(out)


def seen_from(points, centre, radius, rng, noise=0.02):
    near = np.hypot(*(points[:, :2] - centre).T) < radius
    p = points[near] + rng.normal(0, noise, (near.sum(), 3))
    return p, rng.uniform(0.3, 1.0, len(p))


def offset(dx, dy, deg, pivot):
    """T_me_sender: the sender's frame rotated by deg about pivot, then shifted (dx, dy) —
    drift as it looks near the sender, where its anchors are."""
    T = se2(0, 0, np.radians(deg))
    T[:2, 2] = pivot - T[:2, :2] @ pivot + (dx, dy)
    return T


def to_frame(T, p):
    """Points of my frame expressed in a frame that T maps into mine."""
    Ti = np.linalg.inv(T)
    return np.column_stack([apply_se2(Ti, p[:, :2]), p[:, 2]])


def pose_error(T_est, T_true, at):
    d = apply_se2(T_est, at) - apply_se2(T_true, at)
    dyaw = np.degrees(abs(se2_params(T_est)[2] - se2_params(T_true)[2]))
    return float(np.hypot(*d[0])), float(dyaw)


@pytest.fixture(scope="module")
def clouds():
    rng = np.random.default_rng(3)
    layout = warehouse()
    pts = surface_points(layout)
    mine = seen_from(pts, np.array([9.0, 9.0]), 9.0, rng)
    theirs = seen_from(pts, np.array([19.0, 10.0]), 9.0, rng)     # partial overlap
    far = seen_from(pts, np.array([26.0, 4.0]), 3.5, rng)         # none
    return layout, mine, theirs, far


def own_scene(mine, cfg=None):
    """My scene; by default with rotating corrections (align_yaw), which most alignment tests
    exercise: shift-only, the default, is the case without the turn."""
    scene = SharedScene(cfg or SceneConfig(align_yaw=True), SIZE)
    scene.add_own_anchors(*mine)
    return scene


# ---------------------------------------------------------------------- anchors

def test_voxel_fusion_averages_by_confidence():
    scene = SharedScene(SceneConfig(voxel_m=0.2), SIZE)
    scene.add_own_anchors(np.array([[1.02, 1.02, 0.5]]), np.array([0.25]))
    scene.add_anchors(np.array([[1.18, 1.10, 0.5], [3.0, 3.0, 0.5]]), np.array([0.75, 0.5]), sender=1)
    p, c = scene.anchors()
    assert len(p) == 2
    i = int(np.argmin(p[:, 0]))
    np.testing.assert_allclose(p[i], [0.25 * 1.02 + 0.75 * 1.18, 0.25 * 1.02 + 0.75 * 1.10, 0.5])
    assert c[i] == 0.75                        # max confidence of the voxel
    assert len(scene.own_anchors()[0]) == 1    # teammates' anchors stay out of the own map


def test_voxel_memory_is_bounded_and_keeps_the_most_confident():
    cfg = SceneConfig(voxel_m=0.1, max_anchors=100)

    def build():
        rng = np.random.default_rng(0)
        scene = SharedScene(cfg, SIZE)
        for _ in range(5):
            scene.add_own_anchors(rng.uniform(0, 10, (400, 3)), rng.uniform(0, 0.9, 400))
        scene.add_own_anchors(np.array([[5.05, 5.05, 1.05]]), np.array([1.0]))
        return scene.anchors()

    p, c = build()
    assert len(p) == 100 and c.max() == 1.0 and c.min() > 0.8
    p2, c2 = build()                       # eviction is deterministic
    np.testing.assert_array_equal(p, p2)
    np.testing.assert_array_equal(c, c2)


def test_edges_union_and_bounds():
    scene = SharedScene(SceneConfig(edge_cell_m=0.05), SIZE)
    a = np.array([[1.01, 1.01], [2.0, 3.0], [-0.5, 4.0], [50.0, 1.0]])  # the last: far outside
    assert scene.add_edges(a) == 3
    assert scene.add_edges(a[:2]) == 0
    cells = scene.edge_cells()
    assert len(cells) == 3
    d = np.abs(cells[:, None] - a[None, :3]).max(axis=2)   # each point within half a cell
    assert (d.min(axis=0) <= 0.025 + 1e-9).all()


# ---------------------------------------------------------------------- alignment

def align(aligner, sender, P, Q, times=8):
    return [aligner.update(sender, P, Q) for _ in range(times)]


def test_aligner_recovers_a_known_offset(clouds):
    layout, mine, theirs, _ = clouds
    pivot = np.array([19.0, 10.0])
    T_true = offset(0.4, -0.3, 4.0, pivot)
    scene = own_scene(mine)
    P = to_frame(T_true, theirs[0])
    acc = align(scene.aligner, 1, P, scene.own_anchors()[0])
    assert all(acc)
    d, dyaw = pose_error(scene.aligner.transform(1), T_true, pivot)
    assert d < 0.05 and dyaw < 0.5
    # ... and keeps following as the frames drift on
    T_true2 = offset(0.55, -0.2, 5.0, pivot)
    align(scene.aligner, 1, to_frame(T_true2, theirs[0]), scene.own_anchors()[0])
    d, dyaw = pose_error(scene.aligner.transform(1), T_true2, pivot)
    assert d < 0.05 and dyaw < 0.5


def test_alignment_lowers_the_fused_anchor_error(clouds):
    layout, mine, theirs, _ = clouds
    T_true = offset(0.4, -0.3, 4.0, np.array([19.0, 10.0]))
    P = to_frame(T_true, theirs[0])
    scene = own_scene(mine)
    align(scene.aligner, 1, P, scene.own_anchors()[0])
    errors = {}
    for on in (False, True):
        fused = own_scene(mine)
        fused.add_anchors(scene.aligner.apply_xyz(1, P) if on else P, theirs[1], sender=1)
        errors[on] = anchor_error_m(fused.anchors()[0], layout)
    assert errors[True] <= 0.5 * errors[False]


def test_receive_anchors_registers_then_fuses(clouds):
    _, mine, theirs, _ = clouds
    T_true = offset(0.4, -0.3, 4.0, np.array([19.0, 10.0]))
    scene = own_scene(mine)
    n_own = len(scene.own_anchors()[0])
    assert scene.receive_anchors(1, to_frame(T_true, theirs[0]), theirs[1])
    assert scene.aligner.accepted[1] == 1
    assert len(scene.anchors()[0]) > n_own == len(scene.own_anchors()[0])


def test_aligner_rejects_clouds_without_overlap(clouds):
    _, mine, _, far = clouds
    scene = own_scene(mine)
    P = to_frame(offset(0.4, -0.3, 4.0, np.array([26.0, 4.0])), far[0])
    assert not any(align(scene.aligner, 2, P, scene.own_anchors()[0], 3))
    np.testing.assert_array_equal(scene.aligner.transform(2), np.eye(3))
    # a cloud laid over my map that does not fit it (turned 45 deg) is rejected as well
    T = offset(-14.0, 5.0, 45.0, np.array([26.0, 4.0]))
    wrong = np.column_stack([apply_se2(T, far[0][:, :2]), far[0][:, 2]])
    assert np.hypot(*(wrong[:, :2].mean(axis=0) - (12.0, 9.0))) < 1.0   # over my map
    assert not any(align(scene.aligner, 2, wrong, scene.own_anchors()[0], 3))
    np.testing.assert_array_equal(scene.aligner.transform(2), np.eye(3))


def test_align_off_stays_identity(clouds):
    _, mine, theirs, _ = clouds
    cfg = SceneConfig(align=False)
    aligner = FrameAligner(cfg)
    P = to_frame(offset(0.4, -0.3, 4.0, np.array([19.0, 10.0])), theirs[0])
    assert not any(align(aligner, 1, P, own_scene(mine, cfg).own_anchors()[0], 2))
    np.testing.assert_array_equal(aligner.transform(1), np.eye(3))
    np.testing.assert_array_equal(aligner.apply_xy(1, P[:, :2]), P[:, :2])


def test_true_poses_need_no_alignment_nor_fixes(clouds):
    """Ideal perception: every frame is the world frame, so a registration could only add its
    own error; the scene neither aligns nor relocalizes, whatever cfg.align says."""
    _, mine, theirs, _ = clouds
    P = to_frame(offset(0.4, -0.3, 0.0, np.array([19.0, 10.0])), theirs[0])
    scene = SharedScene(SceneConfig(), SIZE, estimated_poses=False)
    scene.add_own_anchors(*mine)
    assert scene.relocalizer is None
    assert not any(scene.receive_anchors(1, P, np.ones(len(P)), t=10.0 * k) for k in range(3))
    np.testing.assert_array_equal(scene.aligner.transform(1), np.eye(3))
    estimated = own_scene(mine, SceneConfig())
    assert estimated.relocalizer is not None
    assert any(estimated.receive_anchors(1, P, np.ones(len(P)), t=10.0 * k) for k in range(3))


def test_apply_helpers_agree_with_the_transform():
    aligner = FrameAligner(SceneConfig())
    aligner._params[4] = np.array([1.0, -2.0, np.pi / 2])
    np.testing.assert_allclose(aligner.apply_xy(4, [[1.0, 0.0]]), [[1.0, -1.0]], atol=1e-12)
    np.testing.assert_allclose(aligner.apply_xyz(4, [[1.0, 0.0, 0.7]]), [[1.0, -1.0, 0.7]], atol=1e-12)
    assert np.isclose(aligner.apply_yaw(4, np.pi), -np.pi / 2)
    np.testing.assert_array_equal(aligner.transform(9), np.eye(3))


def test_a_single_wall_is_not_enough_to_correct_a_frame():
    # One straight wall pins only the direction across it; along it the fit is free to slide
    # (with true poses, parallel shelf faces made corrections of 0.5-0.95 m), so the
    # registration is refused on its constraint and the correction stays the identity.
    rng = np.random.default_rng(0)
    x, z = np.arange(2, 12, 0.1), np.arange(0.15, 1.8, 0.15)
    wall = np.column_stack([np.repeat(x, len(z)), np.full(x.size * z.size, 5.0), np.tile(z, x.size)])
    scene = own_scene((wall + rng.normal(0, 0.02, wall.shape), np.ones(len(wall))))
    P = to_frame(se2(0.4, -0.3, 0.0), wall + rng.normal(0, 0.02, wall.shape))
    assert not any(align(scene.aligner, 1, P, scene.own_anchors()[0]))
    assert scene.aligner.last[1].constraint < scene.cfg.align_min_constraint
    np.testing.assert_array_equal(scene.aligner.transform(1), np.eye(3))

def test_a_correction_the_pose_covariances_rule_out_is_refused(clouds):
    _, mine, theirs, _ = clouds
    T_true = offset(0.4, -0.3, 4.0, np.array([19.0, 10.0]))
    P = to_frame(T_true, theirs[0])
    sure = own_scene(mine)          # both robots believe themselves to within 2 cm
    assert not any(sure.aligner.update(1, P, sure.own_anchors()[0], np.eye(2) * 0.02 ** 2)
                   for _ in range(3))
    assert sure.aligner.correction(1) == (0.0, 0.0, 0.0)
    unsure = own_scene(mine)        # 0.5 m each: a 0.5 m offset is plausible
    acc = [unsure.aligner.update(1, P, unsure.own_anchors()[0], np.eye(2) * 2 * 0.5 ** 2)
           for _ in range(8)]
    assert all(acc)
    d, _ = pose_error(unsure.aligner.transform(1), T_true, np.array([19.0, 10.0]))
    assert d < 0.05


def _pose_cov(sd_xy, sd_yaw):
    return np.diag([sd_xy ** 2, sd_xy ** 2, sd_yaw ** 2])


def test_a_turn_the_heading_covariances_rule_out_is_refused(clouds):
    _, mine, theirs, _ = clouds
    pivot = np.array([19.0, 10.0])
    P = to_frame(offset(0.3, -0.2, 4.0, pivot), theirs[0])   # 4 degrees between the frames
    sure = own_scene(mine)       # both headings known to 0.5 degree: 4 degrees is not plausible
    assert not any(sure.aligner.update(1, P, sure.own_anchors()[0], 2 * _pose_cov(0.5, np.radians(0.5)))
                   for _ in range(3))
    assert sure.aligner.correction(1) == (0.0, 0.0, 0.0)
    unsure = own_scene(mine)     # 3 degrees each: it is
    assert all(unsure.aligner.update(1, P, unsure.own_anchors()[0], 2 * _pose_cov(0.5, np.radians(3.0)))
               for _ in range(8))


def test_a_registration_is_blended_in_at_the_overlap(clouds):
    _, mine, theirs, _ = clouds
    pivot = np.array([19.0, 10.0])
    T_true = offset(0.4, -0.3, 4.0, pivot)
    scene = own_scene(mine)
    assert scene.aligner.update(1, to_frame(T_true, theirs[0]), scene.own_anchors()[0])
    # gain 0.5: half the turn about the overlap and half the shift there, so the overlap
    # (about the sender's anchors' centroid) moves half-way, wherever the frame origin is
    c = apply_se2(np.linalg.inv(T_true), theirs[0][:, :2]).mean(axis=0)
    half = apply_se2(scene.aligner.transform(1), c[None])[0] - c
    full = apply_se2(T_true, c[None])[0] - c
    assert np.hypot(*(half - 0.5 * full)) < 0.03
    assert abs(np.degrees(scene.aligner.correction(1)[2]) - 2.0) < 0.3


def test_confident_robots_shrink_a_registered_offset_towards_zero(clouds):
    """Both robots at 0.1 m std: a 0.3 m offset passes the gate, but the frames' offset is
    N(0, 2 x 0.1^2) a priori and the registration measures it to align_gate_floor_m (0.1 m),
    so the correction settles at S / (S + 0.1^2) = 2/3 of it; at 1 m std it follows (0.995)."""
    _, mine, theirs, _ = clouds
    T_true = offset(0.24, -0.18, 0.0, np.array([19.0, 10.0]))   # 0.3 m
    P = to_frame(T_true, theirs[0])
    moved = {}
    for sd, shrink in ((0.1, True), (0.1, False), (1.0, True)):
        scene = own_scene(mine, SceneConfig(align_shrink=shrink))
        acc = [scene.aligner.update(1, P, scene.own_anchors()[0], 2 * _pose_cov(sd, 0.05))
               for _ in range(12)]
        assert all(acc)
        moved[sd, shrink] = np.hypot(*scene.aligner.correction(1)[:2])
    assert abs(moved[0.1, True] - 0.2) < 0.03
    assert abs(moved[0.1, False] - 0.3) < 0.03
    assert abs(moved[1.0, True] - 0.3) < 0.03


def test_shift_only_alignment_leaves_the_heading(clouds):
    _, mine, theirs, _ = clouds
    T_true = offset(0.4, -0.3, 0.0, np.array([19.0, 10.0]))
    scene = own_scene(mine, SceneConfig(align_yaw=False))
    acc = align(scene.aligner, 1, to_frame(T_true, theirs[0]), scene.own_anchors()[0])
    assert all(acc)
    x, y, yaw = scene.aligner.correction(1)
    assert yaw == 0.0 and np.hypot(x - 0.4, y + 0.3) < 0.05


# ---------------------------------------------------------------------- a fix moves my map

def pose_cov(var):
    return np.diag([var, var, 1e-4])


def drifting_wall(scene, t0, t1, shift, rng, sender=None, x=5.0, var0=0.01, sender_moves=False):
    """A wall at x seen once a second from t0 to t1 while my position variance grows from
    var0 by 0.002 m^2 a second and my error with it, to -shift at t1 (the mean of a random
    walk bridged to that end): what a fix of `shift` at t1 finds. Returns my covariance at t1."""
    var_end = var0 + 0.002 * (t1 - t0)
    for t in np.arange(t0, t1 + 1e-9, 1.0):
        p = np.column_stack([np.full(20, x), rng.uniform(0, 8, 20), rng.uniform(0.2, 1.5, 20)])
        var = var0 + 0.002 * (t - t0)
        p[:, :2] -= np.asarray(shift) * var / var_end
        if sender is None:
            scene.add_own_anchors(p, np.full(len(p), 0.8), pose_cov(var))
        else:
            scene.add_anchors(p, np.full(len(p), 0.8), sender, pose_cov(var) if sender_moves else None)
    return pose_cov(var_end)


def test_a_fix_moves_my_anchors_in_the_fused_map_by_their_share_of_its_shift():
    rng = np.random.default_rng(0)
    scene = SharedScene(SceneConfig(voxel_m=0.2), SIZE)
    cov = drifting_wall(scene, 0.0, 20.0, (0.6, 0.0), rng)
    reference = scene.own_anchors()[0].copy()
    assert np.abs(reference[:, 0] - 5.0).max() > 0.3
    scene.position_fixed(np.array([0.6, 0.0]), cov)
    assert np.abs(scene.anchors()[0][:, 0] - 5.0).max() < 1e-9     # back on the wall, every voxel
    assert np.array_equal(scene.own_anchors()[0], reference)        # the registration reference stays
    # the next fix moves only what came after this one: another wall, seen since
    cov = drifting_wall(scene, 20.0, 30.0, (0.4, 0.0), rng, x=9.0)
    scene.position_fixed(np.array([0.4, 0.0]), cov)
    x = scene.anchors()[0][:, 0]
    assert np.abs(x[x < 7] - 5.0).max() < 1e-9 and np.abs(x[x > 7] - 9.0).max() < 1e-9


def test_a_fix_leaves_teammates_anchors_and_can_be_turned_off():
    rng = np.random.default_rng(1)
    scene = SharedScene(SceneConfig(voxel_m=0.2), SIZE)
    cov = drifting_wall(scene, 0.0, 10.0, (0.5, 0.0), rng, sender=1)
    held = scene.anchors()[0].copy()
    scene.position_fixed(np.array([0.5, 0.0]), cov)
    assert np.array_equal(scene.anchors()[0], held)
    off = SharedScene(SceneConfig(voxel_m=0.2, fix_moves_map=False), SIZE)
    cov = drifting_wall(off, 0.0, 10.0, (0.5, 0.0), rng)
    mine = off.anchors()[0].copy()
    off.position_fixed(np.array([0.5, 0.0]), cov)
    assert np.array_equal(off.anchors()[0], mine)



def test_a_teammates_fix_in_its_header_moves_its_anchors_in_my_fused_map():
    rng = np.random.default_rng(2)
    scene = SharedScene(SceneConfig(voxel_m=0.2), SIZE)
    scene.teammate_header(1, 0.0, (30.0, 0.0), pose_cov(0.01))          # fixes before: only changes count
    cov = drifting_wall(scene, 0.0, 20.0, (0.6, 0.0), rng, sender=1, sender_moves=True)
    scene.teammate_header(1, 19.5, (30.0, 0.0), cov)                     # no fix yet
    moved = scene.anchors()[0].copy()
    assert np.abs(moved[:, 0] - 5.0).max() > 0.3
    scene.teammate_header(1, 18.0, (30.6, 0.0), pose_cov(0.005))        # late and old: ignored
    assert np.array_equal(scene.anchors()[0], moved)
    # fixed by 0.6 m; the sum wraps past 32.768 m on the wire and still reads as +0.6
    scene.teammate_header(1, 21.0, (30.6 - 65.536, 0.0), pose_cov(0.005))
    assert np.abs(scene.anchors()[0][:, 0] - 5.0).max() < 1e-9
    scene.teammate_header(1, 22.0, (30.6 - 65.536, 0.0), pose_cov(0.005))
    assert np.abs(scene.anchors()[0][:, 0] - 5.0).max() < 1e-9         # no change, no move
