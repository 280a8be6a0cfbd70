"""Target detectors, as a robot's camera frame uses them. Each is a class built as Cls(episode)
with two methods:

- labels(image, rgb) -> int HxW: the target label index per pixel, -1 none; its pixels are kept
  out of scan registration (called before the frame's pose is estimated);
- detect(image, eye, rgb, depth, pose, robot, labels) -> (list[Detection], bool HxW target pixels).

image is the render (ground truth: segmentation), rgb and depth the noisy views, pose the
frame's pose estimate, robot the DiffDriveRobot (cam_x, cam_z). Named in
testbed.plugins.DETECTORS; perception.detector picks one."""
from __future__ import annotations

import numpy as np

from testbed.perception.detection import ideal_detections


class ColourTargets:
    """Targets by their colour in the noisy RGB-D (perception/colour_detect.py)."""

    def __init__(self, episode):
        self.ep = episode
        # the episode's ColourDetector where it has one (it serves raw receivers too)
        self.colour = episode.detector or colour_detector(episode.world, episode.cfg)

    def labels(self, image, rgb) -> np.ndarray:
        return self.colour.classify(rgb)

    def detect(self, image, eye, rgb, depth, pose, robot, labels):
        return self.colour.detect(rgb, depth, self.ep.camera.K, pose, robot.cam_x, robot.cam_z,
                                  target_size=self.ep.cfg.world.targets.size, label=labels)


class IdealTargets:
    """Targets from the segmentation mask: every target on the floor in view and in range."""

    def __init__(self, episode):
        self.ep = episode

    def labels(self, image, rgb) -> np.ndarray:
        return np.where(np.isin(image.seg, self.ep.target_ids), 0, -1)

    def detect(self, image, eye, rgb, depth, pose, robot, labels):
        ep = self.ep
        dets = ideal_detections(image.seg, ep.world.target_ids, ep.world.target_labels, ep.world.target_positions(),
                                ep.carry.on_floor(), eye, ep.cfg.perception.detect_range_m,
                                ep.cfg.perception.detect_min_pixels)
        return dets, np.isin(image.seg, ep.target_ids)


def colour_detector(world, cfg):
    """A ColourDetector for the world's target labels, each by the colour it is painted."""
    from testbed.perception.colour_detect import ColourDetector
    from testbed.sim.world import label_colour

    labels = sorted(set(world.target_labels))
    return ColourDetector(labels, {lb: label_colour(lb) for lb in labels}, cfg.perception.detect_min_pixels,
                          max_range=cfg.perception.detect_range_m)


def default_detector(cfg) -> str:
    """The detector a config implies when perception.detector is empty."""
    return "ideal" if cfg.perception.mode == "ideal" else "colour"
