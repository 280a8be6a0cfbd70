"""RGB-D camera rendered by PyBullet's TinyRenderer from a robot's true camera pose.
Returns clean images; noise models are applied separately. The segmentation mask is for
ground truth and scoring only."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from testbed.sensors.camera_model import Intrinsics
from testbed.sensors.settings import CameraConfig


@dataclass
class Frame:
    rgb: np.ndarray      # uint8 HxWx3
    depth: np.ndarray    # float32 HxW metres along the optical axis (clean, before noise)
    seg: np.ndarray      # int32 HxW body unique id, -1 background (ground truth only)
    stamp: float


class RgbdCamera:
    def __init__(self, cfg: CameraConfig, client: int, light_dir=(0.4, 0.3, 1.0)):
        self.cfg = cfg
        self.client = client
        self.K = Intrinsics.from_fov(cfg.width, cfg.height, cfg.fov_deg)
        self.projection = p.computeProjectionMatrixFOV(cfg.fov_deg, cfg.width / cfg.height,
                                                       cfg.near_m, cfg.far_m)
        self.light_dir = list(light_dir)

    def render(self, eye: np.ndarray, R_world_base: np.ndarray, stamp: float) -> Frame:
        """Render from eye (world) looking along the base's +x, up along its +z."""
        fwd, up = R_world_base[:, 0], R_world_base[:, 2]
        view = p.computeViewMatrix(eye.tolist(), (eye + fwd).tolist(), up.tolist())
        c = self.cfg
        _, _, rgba, zbuf, seg = p.getCameraImage(
            c.width, c.height, view, self.projection, renderer=p.ER_TINY_RENDERER,
            lightDirection=self.light_dir, shadow=0,
            physicsClientId=self.client)
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(c.height, c.width, 4)
        zbuf = np.asarray(zbuf, dtype=np.float32).reshape(c.height, c.width)
        depth = c.far_m * c.near_m / (c.far_m - (c.far_m - c.near_m) * zbuf)
        depth[depth >= c.far_m * 0.999] = np.nan  # nothing hit before the far plane
        seg = np.asarray(seg, dtype=np.int32).reshape(c.height, c.width)
        return Frame(rgb=np.ascontiguousarray(rgba[..., :3]), depth=depth.astype(np.float32),
                     seg=seg, stamp=stamp)
