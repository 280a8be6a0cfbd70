"""One robot's camera frame, in data-flow order: sensors (render, depth and RGB noise) ->
estimation (KISS-ICP, EKF, heading) -> perception (detection; then edges and anchors) -> the
run mode's policy -> the robot's scene. Each stage returns what it produced; the episode hands
the pose estimate and the detections to the agent, the mode hands the semantics to the talker
and the scene.

The frame runs in two calls because the edge front end runs on the whole team's frames at once
(one PiDiNet batch a camera round): observe() up to detection, describe() after the edges."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from testbed.scene.carriers import carried_load
from testbed.sensing import Seen


@dataclass
class Frame:
    """A camera frame observed: the render (ground truth, for ideal stages and scoring only),
    the camera eye, and what the robot made of it (pose estimate, noisy images, detections)."""
    image: object      # sensors.camera.Frame
    eye: np.ndarray
    R: np.ndarray      # the camera's orientation, world from camera
    seen: Seen


@dataclass
class Semantics:
    """What a frame adds to the robot's description of the scene, in its own frame."""
    anchors: np.ndarray      # (N, 3) sparse anchor points
    anchor_conf: np.ndarray  # (N,) their confidence
    edge_cells: np.ndarray   # (M, 2) bird's-eye edge cells, world xy
    edge_mask: np.ndarray    # the bird's-eye edge mask those cells come from


class FramePipeline:
    def __init__(self, robot, camera, sensing, cfg, prof):
        """robot: its DiffDriveRobot; camera: the shared RgbdCamera; sensing: its
        IdealSensing or RealisticSensing (noise and estimation)."""
        self.robot, self.camera, self.sensing, self.cfg, self.prof = robot, camera, sensing, cfg, prof

    def observe(self, t: float, agent) -> Frame:
        """Render, add noise, estimate the pose and detect targets. agent is read (its teammates,
        depot), never written."""
        eye, R = self.robot.camera_eye()
        with self.prof.stage("render"):
            image = self.camera.render(eye, R, t)
        seen = self.sensing.camera(image, eye, agent)
        # a box riding on a teammate is its load, not a target to fetch (scene/carriers.py)
        speed = self.cfg.robot.max_speed
        seen.detections = [d for d in seen.detections
                           if carried_load(agent.know, agent.id, d.label, d.xyz, t, speed) is None]
        return Frame(image, eye, R, seen)

    def describe(self, frame: Frame, edge_prob: np.ndarray, anchors) -> Semantics:
        """Anchors and bird's-eye edges of a frame from its edge probabilities; anchors: the
        perception.anchors.SparseAnchors extractor. Moving things (targets, teammates) are left
        out: the scene is what stays."""
        from testbed.perception.edges import bev_cells_to_world, edge_bev

        seen, rb, K, p = frame.seen, self.robot, self.camera.K, self.cfg.perception
        static = np.where(seen.targets | seen.teammates, np.nan, seen.depth)
        with self.prof.stage("anchors"):   # the frame's cloud and floor fit serve its edges too
            cloud = anchors.robot_points(static, K, rb.cam_x, rb.cam_z, stride=p.anchor_stride)
            level = anchors.levelling(static, K, rb.cam_x, rb.cam_z, stride=p.anchor_stride, points=cloud)
            pts, conf = anchors.extract(static, K, seen.pose, rb.cam_x, rb.cam_z, stride=p.anchor_stride, levelling=level,
                                        points=cloud)
        with self.prof.stage("edges"):
            mask, origin = edge_bev(edge_prob, static, K, seen.pose, rb.cam_x, rb.cam_z, p.edge_threshold,
                                    grid=p.edge_grid, cell=p.edge_cell_m, z_min=p.edge_z_min, z_max=p.edge_z_max,
                                    levelling=level)
        return Semantics(pts, conf, bev_cells_to_world(mask, origin, p.edge_cell_m), mask)

    def position_fix(self, fix):
        """Fuse a position fix into the estimate; returns (pose, covariance) after it."""
        return self.sensing.position_fix(fix)
