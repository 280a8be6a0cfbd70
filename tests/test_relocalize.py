"""Cooperative localization: the best-placed reference per voxel, a position fix from a
teammate's anchors, and the covariance-intersection update that fuses it."""
import numpy as np
import pytest

from testbed.estimation.ekf import PoseEKF
from testbed.scene.relocalize import ReferenceAnchors, Relocalizer
from testbed.scene.settings import SceneConfig
from testbed.scene.registration import MIN_FITNESS


def walls(corner=(5.0, 5.0), length=4.0, step=0.1, both=True) -> np.ndarray:
    """Anchors on one or two perpendicular vertical walls meeting at corner."""
    s = np.arange(0.0, length, step)
    z = np.arange(0.2, 1.6, 0.3)
    cx, cy = corner
    pts = [np.column_stack([cx + np.full_like(s, 0.0), cy + s, np.full_like(s, h)]) for h in z]
    if both:
        pts += [np.column_stack([cx + s, cy + np.full_like(s, 0.0), np.full_like(s, h)]) for h in z]
    return np.concatenate(pts)


def _confirmed(cfg, refs, ref_std, mine, my_xy, my_std) -> bool:
    """Whether my view `mine`, seen twice a second apart against references placed with
    ref_std, becomes a fix (the second view confirms the first, unless a gate refuses it)."""
    reloc = Relocalizer(cfg)
    reloc.add_reference(refs, np.diag([ref_std ** 2, ref_std ** 2]))
    cov = np.diag([my_std ** 2, my_std ** 2])
    reloc.fix(10.0, mine, my_xy, cov)
    return reloc.fix(11.0, mine, my_xy, cov) is not None


def test_references_keep_the_best_placed_anchor_per_voxel_and_stay_bounded():
    refs = ReferenceAnchors(0.2, 1000)
    p = np.array([[1.05, 1.05, 0.5]])
    refs.add(p, 0.5)
    refs.add(p + 0.02, 0.1)      # same voxel, better placed: replaces it
    refs.add(p + 0.04, 0.3)      # same voxel, worse: ignored
    assert len(refs) == 1 and refs.var[0] == 0.1
    assert np.allclose(refs.points[0], p[0] + 0.02)
    refs.add(np.array([[np.nan, 0.0, 0.0]]), 0.0)
    assert len(refs) == 1
    small = ReferenceAnchors(0.2, 3)
    small.add(np.array([[0.1, 0.1, 0.1], [1.1, 0.1, 0.1]]), 0.4)
    small.add(np.array([[2.1, 0.1, 0.1], [3.1, 0.1, 0.1]]), 0.1)
    assert len(small) == 3 and sorted(small.var) == [0.1, 0.1, 0.4]   # the worst placed went
    pts, var = small.better_than(0.2)
    assert len(pts) == 2 and np.all(var <= 0.2)


def test_among_equally_placed_references_the_most_confident_stays_whatever_the_order():
    pts = np.array([[1.02, 1.02, 0.5], [1.12, 1.15, 0.5], [1.3, 1.02, 0.5]])   # two share a 0.2 m voxel
    conf = np.array([0.4, 0.9, 0.6])
    kept = []
    for order in ([0, 1, 2], [2, 1, 0], [1, 0, 2]):
        refs = ReferenceAnchors(0.2, 1000)
        refs.add(pts[order], 0.01, conf[order])
        kept.append(refs.points[np.argsort(refs.keys)])
    assert all(np.array_equal(k, kept[0]) for k in kept)
    assert any(np.allclose(p, pts[1]) for p in kept[0]) and not any(np.allclose(p, pts[0]) for p in kept[0])
    later = ReferenceAnchors(0.2, 1000)        # across messages too
    later.add(pts[:1], 0.01, conf[:1])
    later.add(pts[1:2], 0.01, conf[1:2])
    assert len(later) == 1 and np.allclose(later.points[0], pts[1])


def test_anchors_placed_worse_than_any_fix_may_use_are_not_kept():
    cfg = SceneConfig()
    reloc = Relocalizer(cfg)
    loose = (cfg.relocalize_ref_max_std_m * 1.1) ** 2
    reloc.add_reference(walls(), np.diag([loose, loose]))
    assert len(reloc.refs) == 0
    reloc.add_reference(walls(), np.diag([0.01, 0.01]))
    assert len(reloc.refs) > 0


def test_anchors_of_a_robot_that_took_a_fix_are_not_kept():
    """One wrong fix must not spread: a fixed robot never places references, however sure its
    covariance says it is."""
    reloc = Relocalizer(SceneConfig())
    reloc.add_reference(walls(), np.diag([0.01, 0.01]), fixed=True)
    assert len(reloc.refs) == 0
    reloc.add_reference(walls(), np.diag([0.01, 0.01]))
    assert len(reloc.refs) > 0


def test_a_fix_recovers_my_offset_from_well_placed_references():
    cfg = SceneConfig()
    reloc = Relocalizer(cfg)
    truth = walls()
    reloc.add_reference(truth, np.diag([0.01 ** 2, 0.01 ** 2, 1e-4]))
    offset = np.array([0.4, -0.3])                      # my frame has drifted by this
    mine = truth + np.r_[offset, 0.0]
    my_xy = np.array([7.0, 7.0]) + offset
    cov = np.diag([0.5 ** 2, 0.5 ** 2])
    assert reloc.fix(10.0, mine, my_xy, cov) is None          # a candidate, to be confirmed
    fix = reloc.fix(11.0, mine, my_xy, cov)                   # the next view agrees
    assert fix is not None and reloc.accepted == 1
    assert fix.shift == pytest.approx(-offset, abs=0.02)
    assert fix.z == pytest.approx([7.0, 7.0], abs=0.02)
    assert fix.R[0, 0] == pytest.approx(0.01 ** 2 + cfg.relocalize_sigma_m ** 2)


def test_a_far_shift_needs_a_better_fit():
    """Repeating structure fits a view well at a wrong offset: a registration that moves me
    more than relocalize_far_shift_m must reach relocalize_far_fitness, a near one only
    MIN_FITNESS (relocalize_far_fitness at MIN_FITNESS turns the rule off)."""
    cfg = SceneConfig()
    truth = walls()
    s = np.arange(0.55, 3.5, 0.1)                # a row of posts 0.6 m off a wall: seen by me, not in
    unseen = np.concatenate([np.column_stack([5.6 + 0 * s, 5.0 + s, np.full_like(s, h)])   # the references
                             for h in (0.2, 0.5, 0.8, 1.1)])
    assert 0.6 < len(truth) / (len(truth) + len(unseen)) < cfg.relocalize_far_fitness

    def fixed(offset) -> bool:
        mine = np.concatenate([truth, unseen]) + np.r_[offset, 0.0]
        return _confirmed(cfg, truth, 0.01, mine, np.array([7.0, 7.0]) + offset, 0.5)

    assert fixed(np.array([0.15, -0.1]))        # near: the partial overlap is enough
    assert not fixed(np.array([0.4, -0.3]))     # far: the same fit is not
    cfg = SceneConfig(relocalize_far_fitness=MIN_FITNESS)
    assert fixed(np.array([0.4, -0.3]))         # with the rule off it is


def test_a_registration_the_next_view_contradicts_is_not_a_fix():
    cfg = SceneConfig()
    reloc = Relocalizer(cfg)
    truth = walls()
    reloc.add_reference(truth, np.diag([1e-4, 1e-4]))
    cov = np.diag([0.5 ** 2, 0.5 ** 2])
    assert reloc.fix(0.0, truth + [0.4, 0.0, 0.0], (7.0, 7.0), cov) is None
    assert reloc.fix(1.0, truth + [0.0, 0.4, 0.0], (7.0, 7.0), cov) is None   # disagrees
    late = 1.0 + cfg.relocalize_confirm_s + 0.5
    assert reloc.fix(late, truth + [0.0, 0.4, 0.0], (7.0, 7.0), cov) is None  # too late to confirm
    assert reloc.fix(late + 1.0, truth + [0.0, 0.4, 0.0], (7.0, 7.0), cov) is not None


def test_no_fix_from_references_placed_no_better_than_me_or_from_one_wall():
    reloc = Relocalizer(SceneConfig())
    truth = walls()
    reloc.add_reference(truth, np.diag([0.4 ** 2, 0.4 ** 2]))     # as unsure as I am
    mine = truth + [0.3, 0.0, 0.0]
    assert reloc.fix(0.0, mine, (7.0, 7.0), np.diag([0.5 ** 2, 0.5 ** 2])) is None
    one = Relocalizer(SceneConfig())
    wall = walls(both=False)
    one.add_reference(wall, np.diag([1e-4, 1e-4]))
    # one wall pins only the direction across it: the fit could slide along it
    assert one.fix(0.0, wall + [0.3, 0.2, 0.0], (7.0, 7.0), np.diag([0.5 ** 2, 0.5 ** 2])) is None


def test_a_fix_far_beyond_both_covariances_is_refused():
    """The gate: the shift's squared Mahalanobis distance under my covariance plus the fix's
    own against relocalize_gate_chi2. 0.5 m while I believe myself within 0.16 m std is 5.2:
    fused at 9.21 (chi2 99 %), refused at the default."""
    truth = walls()

    def fixed(offset, gate=None) -> bool:
        cfg = SceneConfig() if gate is None else SceneConfig(relocalize_gate_chi2=gate)
        return _confirmed(cfg, truth, 0.01, truth + [offset, 0.0, 0.0], (7.0, 7.0), 0.16)

    assert fixed(0.3)                   # 1.9: plausible
    assert not fixed(0.5)
    assert fixed(0.5, gate=9.21)
    assert not fixed(0.9, gate=9.21)    # 16.8


def test_due_only_after_the_period_and_when_uncertain():
    cfg = SceneConfig()
    reloc = Relocalizer(cfg)
    unsure, sure = np.diag([0.3 ** 2, 0.3 ** 2]), np.diag([0.05 ** 2, 0.05 ** 2])
    assert reloc.due(0.0, unsure) and not reloc.due(0.0, sure)
    reloc.fix(0.0, np.zeros((0, 3)), (0.0, 0.0), unsure)
    assert not reloc.due(cfg.relocalize_period_s / 2, unsure)
    assert reloc.due(cfg.relocalize_period_s, unsure)


def test_covariance_intersection_moves_towards_the_fix_and_never_overcounts_it():
    ekf = PoseEKF((0.0, 0.0, 0.0), np.diag([1.0, 1.0, 0.01]))
    z, R = np.array([0.5, -0.5]), np.diag([0.04, 0.04])
    w = ekf.update_position_ci(z, R)
    assert 0 < w < 1
    assert ekf.pose[:2] == pytest.approx(z, abs=0.1)        # mostly the far better fix
    # the same fix again and again: a Kalman update would shrink the covariance without
    # bound; covariance intersection never goes below what the fix itself says
    for _ in range(20):
        ekf.update_position_ci(z, R)
    assert np.linalg.det(ekf.cov[:2, :2]) >= 0.99 * np.linalg.det(R)
    assert ekf.pose[:2] == pytest.approx(z, abs=1e-3)
    assert np.all(np.linalg.eigvalsh(ekf.kf.P) > 0)
    assert ekf.cov[2, 2] == pytest.approx(0.01)     # the heading, unmeasured, keeps its variance


def test_a_realistic_semantic_episode_fixes_positions_from_teammates(tmp_path):
    import pyarrow.parquet as pq

    from testbed import config
    from testbed.runner import run_to_dir

    # loose settings, so that a short run on `small` tries and makes fixes
    loose = ["run.max_steps=30", "noise.scale=2.0", "scene.relocalize_min_std_m=0.0",
             "scene.relocalize_ref_max_std_m=1.0", "scene.relocalize_ref_ratio=1.0",
             "scene.relocalize_sigma_m=0.3", "scene.align_max_rmse_m=0.12"]
    cfg = config.load("small", overrides=loose, mode="semantic", seed=1)
    m = run_to_dir(cfg, tmp_path / "on", plot=False)
    fixes = m["position_fixes_by_robot"]
    assert len(fixes) == 2 and sum(fixes) > 0
    events = pq.read_table(tmp_path / "on" / "trace.parquet").column("events").to_pylist()
    assert sum(e["kind"] == "fix" for step in events for e in step) == sum(fixes)
    # scored against the truth: the fixes of loose settings are not exact, but not wild either
    assert 0 < m["position_fix_error_median_m"] <= m["position_fix_error_max_m"] < 2.0
    off = config.load("small", overrides=loose + ["scene.relocalize=false", "run.max_steps=3"],
                      mode="semantic", seed=1)
    m_off = run_to_dir(off, tmp_path / "off", plot=False)
    assert "position_fixes_by_robot" not in m_off and "position_fix_error_median_m" not in m_off


def test_own_anchors_become_references_only_when_asked(monkeypatch):
    from testbed import config
    from testbed.episode import Episode

    seen = []
    monkeypatch.setattr(Relocalizer, "add_reference", lambda self, p, cov, conf=None, fixed=False: seen.append(len(p)))
    for own in (False, True):
        seen.clear()
        cfg = config.load("small", overrides=["run.max_steps=2", f"scene.relocalize_own={str(own).lower()}"],
                          mode="semantic", robots=1)
        Episode(cfg).run()     # one robot: no teammate sends anything, so only its own anchors
        assert (len(seen) > 0) == own
