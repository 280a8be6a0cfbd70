"""Edge front ends: one camera round's edge probabilities, one HxW float map per robot's frame.
Each is a class built as Cls(cfg, K) with predict(frames) -> a sequence of np.ndarray, frames being
pipeline.Frame objects (the render in .image, the noisy view in .seen). A front end may also
have start(frame): the episode calls it as soon as a robot's frame is observed, so that the
edges can be computed beside the next robot's frame; predict() then returns them. Named in
testbed.plugins.EDGES; perception.edge_front_end picks one."""
from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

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


_worker: tuple[int, ThreadPoolExecutor] | None = None   # (the process id it belongs to, the pool)


def _edge_worker() -> ThreadPoolExecutor:
    """One background thread per process for edge inference: OpenVINO releases the GIL while
    it infers, so the episode's own thread meanwhile renders and registers the next frames.
    One thread keeps inferences in order and never runs two at once on the compiled model.
    A forked child (sweeps, the scaling table) makes its own: the parent's thread is not in it."""
    global _worker
    if _worker is None or _worker[0] != os.getpid():
        _worker = (os.getpid(), ThreadPoolExecutor(1, thread_name_prefix="edges"))
    return _worker[1]


class PidinetEdges:
    """PiDiNet (perception.edge_model) on every robot's noisy RGB. Built with the episode:
    loading torch and the weights costs seconds, once, not a camera frame's cost.

    With perception.edge_overlap and the OpenVINO backend, start(frame) infers a frame in the
    background while the episode goes on with the next robot's; its probabilities are the
    same bits as a batch's (OpenVINO computes each image of a batch on its own)."""

    def __init__(self, cfg, K):
        from testbed.perception.pidinet import EdgeDetector

        p = cfg.perception
        self.net = EdgeDetector(p.edge_model, threads=cfg.run.threads, precision=p.edge_precision,
                                backend=p.edge_backend)
        self.overlap = p.edge_overlap and self.net.backend == "openvino"
        self._started: dict[int, tuple[object, object]] = {}   # id(frame) -> (frame, its future)

    def start(self, frame) -> None:
        if self.overlap:
            self._started[id(frame)] = (frame, _edge_worker().submit(self.net.predict, frame.seen.rgb[None]))

    def predict(self, frames) -> Sequence[np.ndarray]:
        started, self._started = self._started, {}
        if not self.overlap:
            return list(self.net.predict(np.stack([f.seen.rgb for f in frames])))
        rest = [f for f in frames if id(f) not in started]
        batch = _edge_worker().submit(self.net.predict, np.stack([f.seen.rgb for f in rest])) if rest else None
        parts, k = [], 0
        for f in frames:
            if id(f) in started:
                parts.append((started[id(f)][1], 0))
            else:
                parts.append((batch, k))
                k += 1
        return Arriving(parts)


class Arriving(Sequence):
    """Edge probabilities still inferring in the background, in the frames' order: an item
    waits for its own frame only, so that the caller works on the first robots' edges while
    the last robot's are computed. (A profiler stage around predict() then sees none of the
    wait: it falls in whatever stage first reads a late frame's edges.)"""

    def __init__(self, parts):
        self._parts = parts   # per frame: (the future of its batch, its index in that batch)

    def __len__(self) -> int:
        return len(self._parts)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        future, k = self._parts[i]
        return future.result()[k]


def default_front_end(cfg) -> str:
    """The front end a config implies when perception.edge_front_end is empty."""
    if cfg.perception.mode == "ideal":
        return "ideal"
    return "canny" if cfg.perception.edge_model == "canny" else "pidinet"
