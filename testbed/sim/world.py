"""Builds a Layout in a PyBullet physics client: floor, walls, obstacles, depot, targets.
Every call passes this world's client id, so worlds run side by side in one process."""
from __future__ import annotations

import math
import zlib

import numpy as np
import pybullet as p

from testbed.assets import urdf_path
from testbed.config import ConfigError, WorldConfig
from testbed.sim.layout import Layout

LABEL_COLOURS = {
    "red": (0.85, 0.1, 0.1, 1), "green": (0.1, 0.75, 0.15, 1), "blue": (0.1, 0.25, 0.9, 1),
    "yellow": (0.9, 0.85, 0.1, 1), "purple": (0.6, 0.15, 0.7, 1), "cyan": (0.1, 0.8, 0.85, 1),
}
KIND_COLOURS = {
    "shelf": (0.55, 0.45, 0.35, 1), "pillar": (0.6, 0.6, 0.62, 1), "pallet": (0.7, 0.55, 0.3, 1),
    "wall": (0.8, 0.8, 0.78, 1), "box": (0.5, 0.5, 0.55, 1),
}
FLOOR_COLOUR = (0.42, 0.42, 0.45, 1)


def label_colour(label: str) -> tuple:
    if label in LABEL_COLOURS:
        return LABEL_COLOURS[label]
    h = sum(map(ord, label))
    return ((h * 37 % 255) / 255, (h * 91 % 255) / 255, (h * 53 % 255) / 255, 1)


class SimWorld:
    """The static world plus the movable targets, in one PyBullet client."""

    def __init__(self, cfg: WorldConfig, layout: Layout, physics_hz: float,
                 texture_seed: int | None = None, solver_iterations: int = 10):
        self.cfg = cfg
        self.layout = layout
        self.client = p.connect(p.DIRECT)
        c = self.client
        # Texture variants and phases per body, from texture_seed or else from the layout
        # (itself made from the world seed): the same seed gives the same look.
        self._texture_rng = np.random.default_rng(
            layout_seed(layout) if texture_seed is None else texture_seed)
        self._textures: dict[tuple[str, int], int] = {}
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setTimeStep(1.0 / physics_hz, physicsClientId=c)
        p.setPhysicsEngineParameter(numSolverIterations=solver_iterations, physicsClientId=c)
        w, h = layout.size
        self.floor = self._box((w / 2, h / 2, -0.05), (w / 2 + 1, h / 2 + 1, 0.05), FLOOR_COLOUR,
                               "floor")
        self.static_ids: list[int] = [self.floor]
        wh, t = cfg.wall_height, 0.1
        for centre, half in [((w / 2, -t, wh / 2), (w / 2 + 2 * t, t, wh / 2)),
                             ((w / 2, h + t, wh / 2), (w / 2 + 2 * t, t, wh / 2)),
                             ((-t, h / 2, wh / 2), (t, h / 2, wh / 2)),
                             ((w + t, h / 2, wh / 2), (t, h / 2, wh / 2))]:
            self.static_ids.append(self._box(centre, half, KIND_COLOURS["wall"], "wall"))
        for b in layout.boxes:
            self.static_ids.append(self._box((b.x, b.y, b.height / 2), (b.sx / 2, b.sy / 2, b.height / 2),
                                             KIND_COLOURS[b.kind], b.kind))
        for m in cfg.models:
            self.static_ids.append(self._model(m))
        x0, y0, x1, y1 = layout.depot
        self.depot_id = p.loadURDF(urdf_path("depot.urdf"), [(x0 + x1) / 2, (y0 + y1) / 2, 0],
                                   useFixedBase=True, globalScaling=min(x1 - x0, y1 - y0),
                                   physicsClientId=c)
        self.target_ids: list[int] = []
        self.target_labels: list[str] = []
        size = cfg.targets.size
        for x, y, label in layout.targets:
            tid = p.loadURDF(urdf_path("target.urdf"), [x, y, size / 2 + 0.001],
                             globalScaling=size / 0.25, physicsClientId=c)
            p.changeVisualShape(tid, -1, rgbaColor=label_colour(label), physicsClientId=c)
            self.target_ids.append(tid)
            self.target_labels.append(label)

    def _box(self, centre, half, rgba, kind: str | None = None) -> int:
        """A static box; with cfg.textures and a kind, textured with one of its variants."""
        c = self.client
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
        if not (self.cfg.textures and kind):
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=c)
            return p.createMultiBody(0, col, vis, basePosition=centre, physicsClientId=c)
        from testbed.sim import textures

        rng = self._texture_rng
        variant = int(rng.integers(textures.VARIANTS))
        # floor seams on the world's metre grid, shelf uprights at the segment ends, the
        # foot of every texture at the floor; other patterns start anywhere along u
        if kind == "floor":
            phase = (0.0, 0.0)
        elif kind == "shelf":
            phase = (-(centre[0] - half[0]) / textures.PERIOD_M[kind][0], 0.0)
        else:
            phase = (float(rng.random()), 0.0)
        vis = textures.box_visual(c, centre, half, kind, phase)
        body = p.createMultiBody(0, col, vis, basePosition=centre, physicsClientId=c)
        key = (kind, variant)
        if key not in self._textures:
            self._textures[key] = textures.load_texture(kind, variant, c)
        p.changeVisualShape(body, -1, textureUniqueId=self._textures[key], rgbaColor=[1, 1, 1, 1],
                            physicsClientId=c)
        return body

    def _model(self, m) -> int:
        path = urdf_path(m.path)
        orn = p.getQuaternionFromEuler([0, 0, m.yaw])
        try:
            if path.endswith(".sdf"):
                ids = p.loadSDF(path, globalScaling=m.scale, physicsClientId=self.client)
                for i in ids:
                    p.resetBasePositionAndOrientation(i, [m.x, m.y, m.z], orn, physicsClientId=self.client)
                return ids[0]
            return p.loadURDF(path, [m.x, m.y, m.z], orn, useFixedBase=True,
                              globalScaling=m.scale, physicsClientId=self.client)
        except p.error as e:
            raise ConfigError(f"cannot load model {m.path}: {e}") from None

    def target_position(self, i: int) -> np.ndarray:
        pos, _ = p.getBasePositionAndOrientation(self.target_ids[i], physicsClientId=self.client)
        return np.asarray(pos)

    def target_positions(self) -> np.ndarray:
        return np.array([self.target_position(i) for i in range(len(self.target_ids))]).reshape(-1, 3)

    def in_depot(self, x: float, y: float, margin: float = 0.0) -> bool:
        x0, y0, x1, y1 = self.layout.depot
        return x0 - margin <= x <= x1 + margin and y0 - margin <= y <= y1 + margin

    def step(self, n: int) -> None:
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.client)

    def close(self) -> None:
        if p.isConnected(self.client):
            p.disconnect(self.client)


def layout_seed(layout: Layout) -> int:
    """A stable integer from a layout's obstacles (the same layout gives the same seed)."""
    text = repr([(round(b.x, 4), round(b.y, 4), round(b.sx, 4), round(b.sy, 4), b.kind)
                 for b in layout.boxes] + [layout.size])
    return zlib.crc32(text.encode())


def yaw_of(quat) -> float:
    x, y, z, w = quat
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
