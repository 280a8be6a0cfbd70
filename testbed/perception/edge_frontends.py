"""Edge front ends: one camera round's edge probabilities, one HxW float map per robot's frame.
Each is a class built as Cls(cfg, K) with predict(frames) -> list[np.ndarray], frames being
pipeline.Frame objects (the render in .image, the noisy view in .seen). Named in
testbed.plugins.EDGES; perception.edge_front_end picks one."""
from __future__ import annotations

import numpy as np


class IdealEdges:
    """Ground-truth edges from segmentation and depth (ideal perception)."""

    def __init__(self, cfg, K):
        self.K = K

    def predict(self, frames) -> list[np.ndarray]:
        from testbed.perception.edges import gt_edges

        return [gt_edges(f.image.seg, f.image.depth, self.K).astype(np.float32) for f in frames]


class CannyEdges:
    """OpenCV Canny on the noisy RGB."""

    def __init__(self, cfg, K):
        pass

    def predict(self, frames) -> list[np.ndarray]:
        from testbed.perception.edges import canny_edges

        return [canny_edges(f.seen.rgb) for f in frames]


class PidinetEdges:
    """PiDiNet (perception.edge_model) on every robot's noisy RGB at once. Built with the
    episode: loading torch and the weights costs seconds, once, not a camera frame's cost."""

    def __init__(self, cfg, K):
        from testbed.perception.pidinet import EdgeDetector

        p = cfg.perception
        self.net = EdgeDetector(p.edge_model, threads=cfg.run.threads, precision=p.edge_precision,
                                backend=p.edge_backend)

    def predict(self, frames) -> list[np.ndarray]:
        return list(self.net.predict(np.stack([f.seen.rgb for f in frames])))


def default_front_end(cfg) -> str:
    """The front end a config implies when perception.edge_front_end is empty."""
    if cfg.perception.mode == "ideal":
        return "ideal"
    return "canny" if cfg.perception.edge_model == "canny" else "pidinet"
