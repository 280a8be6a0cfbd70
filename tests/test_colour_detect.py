"""Colour-based target detection on a small real PyBullet render (the mask is only read
here, to score)."""
import math

import numpy as np
import pybullet as p
import pytest

from testbed.perception.colour_detect import DISTRACTOR_COLOURS, ColourDetector
from testbed.sensors.camera import RgbdCamera
from testbed.sensors.settings import CameraConfig
from testbed.sim.world import FLOOR_COLOUR, KIND_COLOURS, LABEL_COLOURS

CAM_X, CAM_Z = 0.22, 0.4
POSE = (0.0, 0.0, 0.0)
SIZE = 0.25
# targets on the floor: label -> (x, y, yaw); all within 3 m of the camera
TARGETS = {"red": (1.8, 0.6, 0.0), "green": (2.4, -0.2, math.radians(30)), "blue": (1.5, -0.8, 0.0)}
# things that must not be detected: (centre, half extents, rgba)
DISTRACTORS = {
    "robot": ((2.8, 1.5, 0.16), (0.25, 0.25, 0.09), DISTRACTOR_COLOURS["robot"] + (1,)),
    "shelf": ((3.6, -1.0, 0.5), (0.3, 0.4, 0.5), KIND_COLOURS["shelf"]),
    "carried": ((2.8, 0.0, 0.45), (SIZE / 2,) * 3, LABEL_COLOURS["red"]),
    "depot": ((1.2, 0.3, 0.002), (0.3, 0.3, 0.002), (0.2, 0.8, 0.3, 1)),
}


def _box(c, centre, half, rgba, yaw=0.0):
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=list(half), rgbaColor=list(rgba), physicsClientId=c)
    return p.createMultiBody(0, -1, vis, basePosition=list(centre),
                             baseOrientation=p.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=c)


@pytest.fixture(scope="module")
def scene():
    c = p.connect(p.DIRECT)
    _box(c, (5, 0, -0.05), (10, 10, 0.05), FLOOR_COLOUR)
    _box(c, (6, 0, 1.25), (0.1, 6, 1.25), KIND_COLOURS["wall"])
    ids = {k: _box(c, (x, y, SIZE / 2), (SIZE / 2,) * 3, LABEL_COLOURS[k], yaw)
           for k, (x, y, yaw) in TARGETS.items()}
    ids.update({k: _box(c, *v) for k, v in DISTRACTORS.items()})
    cam = RgbdCamera(CameraConfig(), c)
    f = cam.render(np.array([CAM_X, 0.0, CAM_Z]), np.eye(3), 0.0)
    p.disconnect(c)
    return cam.K, f, ids


@pytest.fixture(scope="module")
def detector():
    return ColourDetector(list(LABEL_COLOURS), LABEL_COLOURS)


def _noisy(f, rng, gain):
    """RGB with exposure gain and additive noise (sigma 0.02 of full scale); depth with
    Kinect-like axial noise and 1 % dropout."""
    rgb = f.rgb.astype(np.float32) / 255 * gain + rng.normal(0, 0.02, f.rgb.shape)
    rgb = np.clip(np.rint(rgb * 255), 0, 255).astype(np.uint8)
    z = f.depth
    depth = z + rng.normal(0, 1, z.shape) * (0.0012 + 0.0019 * (z - 0.4) ** 2)
    depth[rng.random(z.shape) < 0.01] = np.nan
    return rgb, depth.astype(np.float32)


def _score(dets):
    """(recall, errors) against TARGETS; asserts every detection is a true target's."""
    errs = {}
    for d in dets:
        assert d.label in TARGETS, d
        x, y, _ = TARGETS[d.label]
        e = math.hypot(d.xyz[0] - x, d.xyz[1] - y)
        assert e < 0.3, (d.label, e)                  # no detection off a true target
        errs[d.label] = min(e, errs.get(d.label, np.inf))
    return len(errs) / len(TARGETS), list(errs.values())


def test_clean_detections(scene, detector):
    K, f, ids = scene
    dets, mask = detector.detect(f.rgb, f.depth, K, POSE, CAM_X, CAM_Z, SIZE)
    recall, errs = _score(dets)
    assert recall == 1.0 and len(dets) == 3
    assert np.median(errs) <= 0.1 and max(errs) <= 0.15
    for d in dets:
        assert d.truth == -1 and d.pixels >= 4
        assert abs(d.xyz[2] - SIZE / 2) < 0.06
        rng = math.hypot(d.xyz[0] - CAM_X, d.xyz[1])
        assert d.sigma == pytest.approx(0.02 + 0.02 * rng, abs=0.02)
    # the mask covers the targets and the carried one, not the robot, shelf or depot plate
    for k in TARGETS:
        assert mask[f.seg == ids[k]].mean() > 0.8
    assert mask[f.seg == ids["carried"]].mean() > 0.8
    for k in ("robot", "shelf", "depot"):
        assert (f.seg == ids[k]).sum() > 20 and not mask[f.seg == ids[k]].any()


@pytest.mark.parametrize("gain", [0.8, 1.0, 1.2])
def test_noisy_detections(scene, detector, gain):
    K, f, _ = scene
    rng = np.random.default_rng(int(gain * 10))
    errs = []
    for _ in range(3):
        rgb, depth = _noisy(f, rng, gain)
        dets, _ = detector.detect(rgb, depth, K, POSE, CAM_X, CAM_Z, SIZE)
        recall, e = _score(dets)
        assert recall == 1.0 and len(dets) == 3
        errs += e
    assert np.median(errs) <= 0.15


def test_detections_are_in_the_estimated_frame(scene, detector):
    K, f, _ = scene
    est = (0.7, -0.4, 0.3)                            # where the robot believes it is
    dets, _ = detector.detect(f.rgb, f.depth, K, est, CAM_X, CAM_Z, SIZE)
    c, s = math.cos(est[2]), math.sin(est[2])
    assert len(dets) == 3
    for d in dets:
        x, y, _ = TARGETS[d.label]
        expected = np.array([c * x - s * y + est[0], s * x + c * y + est[1]])
        assert np.linalg.norm(d.xyz[:2] - expected) <= 0.15


def test_no_detection_on_distractor_colours(detector):
    """Uniform patches of distractor colours, shaded, exposed and noisy, match no label;
    target colours under the same treatment match their own. TinyRenderer shades a face
    between 0.6 (ambient only) and about 1.0 of its colour; 0.45 leaves a margin."""
    rng = np.random.default_rng(1)
    shades = np.linspace(0.45, 1.0, 8)
    others = dict(DISTRACTOR_COLOURS, shelf=KIND_COLOURS["shelf"][:3], pallet=KIND_COLOURS["pallet"][:3],
                  floor=FLOOR_COLOUR[:3], wall=KIND_COLOURS["wall"][:3], wheel=(0.1, 0.1, 0.1))
    for gain in (0.8, 1.2):
        for name, col in others.items():
            img = np.concatenate([np.full((16, 16, 3), np.array(col[:3]) * s) for s in shades], axis=1)
            img = np.clip(np.rint((img * gain + rng.normal(0, 0.02, img.shape)) * 255), 0, 255)
            assert (detector.classify(img.astype(np.uint8)) < 0).all(), name
        for k, name in enumerate(detector.labels):
            col = np.array(LABEL_COLOURS[name][:3])
            img = np.concatenate([np.full((16, 16, 3), col * s) for s in shades], axis=1)
            img = np.clip(np.rint((img * gain + rng.normal(0, 0.02, img.shape)) * 255), 0, 255)
            assert (detector.classify(img.astype(np.uint8)) == k).mean() > 0.99, name


def test_far_targets_and_nothing_in_view(scene, detector):
    K, f, _ = scene
    near_only = ColourDetector(list(LABEL_COLOURS), LABEL_COLOURS, max_range=1.6)
    dets, _ = near_only.detect(f.rgb, f.depth, K, POSE, CAM_X, CAM_Z, SIZE)
    assert [d.label for d in dets] == ["blue"]        # the only target within 1.6 m
    grey = np.full_like(f.rgb, 107)
    dets, mask = detector.detect(grey, f.depth, K, POSE, CAM_X, CAM_Z, SIZE)
    assert dets == [] and not mask.any()
