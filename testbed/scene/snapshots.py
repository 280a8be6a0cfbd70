"""Snapshots of one robot's shared scene during a run (semantic mode), drawn after it.

Taking one copies the robot's edge grid (bit-packed), its fused anchors (x, y as float32), its
objects and both poses; drawing waits for the end of the run (report/scene_plot.py), so the
episode's loop pays only for the copies: every `run.snapshot_every` steps and at the last step.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Snapshot:
    step: int
    robot: int
    edge_bits: np.ndarray        # np.packbits of the edge grid [i along x, j along y]
    edge_shape: tuple[int, int]
    edge_origin: np.ndarray      # (x, y) of the grid's corner
    edge_cell: float
    anchors_xy: np.ndarray       # N x 2 float32, fused anchors in the robot's frame
    objects: list[tuple[float, float, str, int]]   # x, y, label, status
    pose_est: tuple[float, float, float]
    pose_true: tuple[float, float, float]

    def edge_grid(self) -> np.ndarray:
        n = self.edge_shape[0] * self.edge_shape[1]
        return np.unpackbits(self.edge_bits, count=n).reshape(self.edge_shape).astype(bool)


class SnapshotTaker:
    def __init__(self, every: int, robot: int):
        self.every, self.robot = every, robot
        self.items: list[Snapshot] = []

    def maybe(self, step: int, agents, robots, last: bool = False) -> None:
        """Take robot self.robot's snapshot when step is due (or last), once per step."""
        if self.every <= 0 or self.robot >= len(agents):
            return
        if not (last or step % self.every == 0) or (self.items and self.items[-1].step == step):
            return
        a = agents[self.robot]
        scene = a.know.scene
        if scene is None:
            return
        mask, origin, cell = scene.edge_mask()
        pts = scene.anchors()[0]
        self.items.append(Snapshot(
            step, self.robot, np.packbits(mask, axis=None), mask.shape, origin, cell,
            np.asarray(pts[:, :2], dtype=np.float32).copy(),
            [(e.x, e.y, e.label, int(e.status)) for e in a.know.objects.entities.values()],
            tuple(float(v) for v in a.pose[:3]), tuple(float(v) for v in robots[self.robot].true_pose())))
