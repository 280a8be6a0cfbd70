import cv2
import numpy as np
import pytest

from testbed.edge_training.evaluate import canny_best, match_edges, nms, ods_ois, tolerance_px

SIZE = 128  # tolerance 0.0075 x diagonal = 1.36 px, so a 1-px shift is within it


def _scene(seed):
    """A synthetic RGB image with a rectangle and a disc, and its 1-px boundary map."""
    rng = np.random.default_rng(seed)
    img = np.full((SIZE, SIZE, 3), 60, np.uint8)
    x, y = (int(v) for v in rng.integers(10, 50, 2))
    cv2.rectangle(img, (x, y), (x + 50, y + 40), (200, 120, 50), -1)
    cx, cy = (int(v) for v in rng.integers(50, 90, 2))
    cv2.circle(img, (cx, cy), 25, (30, 200, 90), -1)
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    gt = gray != cv2.erode(gray, np.ones((3, 3), np.uint8))
    return img, gt


@pytest.fixture(scope="module")
def scenes():
    return [_scene(seed) for seed in range(3)]


def test_tolerance_is_bsds_fraction_of_diagonal():
    assert tolerance_px((SIZE, SIZE)) == pytest.approx(0.0075 * SIZE * np.sqrt(2))


def test_match_edges_is_one_to_one_within_tolerance():
    gt = np.zeros((32, 32), bool)
    gt[4:28, 10] = True
    assert match_edges(gt, gt, 1.5) == (24, 24, 24, 24)
    assert match_edges(np.roll(gt, 1, axis=1), gt, 1.5) == (24, 24, 24, 24)
    assert match_edges(np.roll(gt, 3, axis=1), gt, 1.5) == (0, 24, 0, 24)
    double = gt | np.roll(gt, 1, axis=1)  # two lines near one: only one can match
    assert match_edges(double, gt, 1.5) == (24, 48, 24, 24)
    assert match_edges(np.zeros_like(gt), gt, 1.5) == (0, 0, 0, 24)


def test_nms_thins_a_blurred_ridge():
    line = np.zeros((40, 40), np.float32)
    line[5:35, 20] = 1
    ridge = cv2.GaussianBlur(line, (0, 0), 1.5)
    thin = nms(ridge / ridge.max())
    assert np.array_equal(np.argwhere(thin[10:30] > 0.2)[:, 1], np.full(20, 20))


def test_perfect_shifted_and_empty_predictions(scenes):
    gts = [gt for _, gt in scenes]
    perfect = ods_ois([gt.astype(np.float32) for gt in gts], gts)
    assert perfect["ods"] == pytest.approx(1.0) and perfect["ois"] == pytest.approx(1.0)
    shifted = ods_ois([np.roll(gt, 1, axis=1).astype(np.float32) for gt in gts], gts)
    assert shifted["ods"] > 0.99 and shifted["ois"] > 0.99
    empty = ods_ois([np.zeros(gt.shape, np.float32) for gt in gts], gts)
    assert empty["ods"] == 0 and empty["ois"] == 0


def test_blurred_prediction_scores_high_and_noise_low(scenes):
    gts = [gt for _, gt in scenes]
    blurred = [cv2.GaussianBlur(gt.astype(np.float32), (0, 0), 1.5) for gt in gts]
    good = ods_ois([b / b.max() for b in blurred], gts, thresholds=[0.1, 0.2, 0.3, 0.5])
    assert good["ods"] > 0.85 and good["ods_threshold"] in (0.1, 0.2, 0.3, 0.5)
    rng = np.random.default_rng(0)
    noise = ods_ois([rng.random(gt.shape) for gt in gts], gts)
    assert noise["ods"] < 0.3 and noise["ois"] < 0.3


def test_canny_best_on_synthetic_scenes(scenes):
    images = [img for img, _ in scenes]
    gts = [gt for _, gt in scenes]
    result = canny_best(images, gts)
    low, high = result["thresholds"]
    assert low < high
    assert 0.6 < result["ods"] <= result["ois"] <= 1
