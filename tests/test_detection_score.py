"""Detection scoring against ground truth: visibility, one-to-one matching, exclusions, and
the pose swap that separates the detector's error from the localisation error."""
import math

import numpy as np
import pytest

from testbed.perception.detection import Detection
from testbed.scoring.detection_score import DetectionScore

IDS = [10, 11, 12, 13]
LABELS = ["red", "green", "red", "blue"]
# true centres: two within 3 m of the camera at the origin, one at 5 m, one at 1 m
POS = np.array([[2.0, 0.0, 0.125], [1.0, 1.0, 0.125], [5.0, 0.0, 0.125], [1.0, 0.0, 0.125]])
EYE = np.array([0.0, 0.0, 0.4])
POSE = (0.0, 0.0, 0.0)


def _seg(pixels: dict) -> np.ndarray:
    """A 96 x 128 mask with the given number of pixels per body id."""
    seg = np.full(96 * 128, -1, np.int32)
    i = 0
    for body, n in pixels.items():
        seg[i:i + n] = body
        i += n
    return seg.reshape(96, 128)


def _det(label, xyz):
    return Detection(label, np.array(xyz, float), 0.05, 30)


def test_recall_error_and_false_positives():
    s = DetectionScore(IDS, LABELS)
    seg = _seg({10: 40, 11: 40, 12: 8, 13: 5})      # 13 has too few pixels to count as visible
    dets = [_det("red", [2.1, 0.0, 0.125]),          # target 0, 0.1 m off
            _det("red", [5.0, 0.2, 0.125]),          # target 2: beyond 3 m, matched but not scored
            _det("blue", [3.0, 3.0, 0.125])]         # nothing there: a false positive
    s.add(seg, EYE, POS, np.ones(4, bool), dets, POSE, POSE)
    m = s.metrics()
    assert m["detection_frames"] == 1 and m["detection_visible_3m"] == 2   # targets 0 and 1
    assert m["detection_recall_3m"] == pytest.approx(0.5)                  # 1 (green) missed
    assert m["detection_median_error_m"] == pytest.approx(0.1)
    assert m["detection_median_error_local_m"] == pytest.approx(0.1)
    assert m["detection_false_positives"] == 1
    assert s.misses == [(pytest.approx(math.sqrt(2)), 40)]


def test_carried_delivered_and_too_near_are_not_scored_and_a_kept_load_is_a_false_positive():
    s = DetectionScore(IDS, LABELS, min_range_m=1.5)
    seg = _seg({10: 40, 11: 40, 13: 40})
    on_floor = np.array([False, True, True, True])   # 0 carried (or delivered)
    dets = [_det("red", [2.0, 0.0, 0.125])]          # kept as a target: the carried one, no free target
    s.add(seg, EYE, POS, on_floor, dets, POSE, POSE)
    m = s.metrics()
    assert m["detection_visible_3m"] == 0            # 1 and 3 are nearer than 1.5 m
    assert m["detection_recall_3m"] is None and m["detection_false_positives"] == 1
    s.add(seg, EYE, POS, on_floor, [], POSE, POSE)   # matched to its load by the robot: nothing kept
    assert s.metrics()["detection_false_positives"] == 1


def test_one_to_one_matching():
    s = DetectionScore(IDS, LABELS)
    seg = _seg({10: 40})
    dets = [_det("red", [2.05, 0.0, 0.125]), _det("red", [1.9, 0.0, 0.125])]  # twice the same box
    s.add(seg, EYE, POS, np.ones(4, bool), dets, POSE, POSE)
    m = s.metrics()
    assert m["detection_recall_3m"] == 1.0 and m["detection_median_error_m"] == pytest.approx(0.05)
    assert m["detection_false_positives"] == 1


def test_pose_error_separated_from_detector_error():
    """The robot believes it is 0.4 m left of where it is: its detection lands 0.4 m off in the
    world, but the detector itself was exact."""
    s = DetectionScore(IDS, LABELS)
    seg = _seg({10: 40})
    est, true = (0.0, 0.4, 0.0), (0.0, 0.0, 0.0)
    s.add(seg, EYE, POS, np.ones(4, bool), [_det("red", [2.0, 0.4, 0.125])], est, true)
    m = s.metrics()
    assert m["detection_recall_3m"] == 1.0
    assert m["detection_median_error_m"] == pytest.approx(0.4)
    assert m["detection_median_error_local_m"] == pytest.approx(0.0, abs=1e-9)


def test_rotated_pose_swap():
    s = DetectionScore(IDS, LABELS)
    seg = _seg({10: 40})
    # believed pose rotated by 90 degrees about a shifted origin; the detection is the true
    # target's position expressed in that belief
    est, true = (1.0, 1.0, math.pi / 2), (0.0, 0.0, 0.0)
    s.add(seg, EYE, POS, np.ones(4, bool), [_det("red", [1.0, 3.0, 0.125])], est, true)
    assert s.metrics()["detection_median_error_local_m"] == pytest.approx(0.0, abs=1e-9)


def test_episode_reports_detection_metrics():
    from testbed import config
    from testbed.episode import Episode
    from testbed.sim.quiet import quiet_stdout

    cfg = config.load("small", overrides=["run.max_steps=8"], mode="oracle", robots=2, seed=0)
    with quiet_stdout():
        ep = Episode(cfg)
    m = ep.run().metrics
    assert m["detection_frames"] > 0 and m["detection_visible_3m"] >= 0
    assert m["detection_false_positives"] >= 0
    for k in ("detection_recall_3m", "detection_median_error_m", "detection_median_error_local_m"):
        assert k in m and (m[k] is None or m[k] >= 0)
