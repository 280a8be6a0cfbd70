"""Simulated edge-detection data: noisy RGB from the robots' camera and geometric ground truth.

Each image comes from a random world (the shipped "warehouse" or "small" layout with seeded
jitter of its shelves, pillars, pallets, wall height and targets, textured surfaces, and a few
robots parked as props) seen from a random free pose: camera 0.4 m above the floor as on the
robots, random yaw, a degree or so of pitch and roll, a random light direction, and the RGB
noise model at its nominal settings times a random scale in [0.5, 1.5]. Ground truth is
`gt_edges(seg, clean depth, K)`: outlines, depth discontinuities and creases, never texture.

Resolution: 128 x 96, the robots' camera (CameraConfig defaults), so the model is trained at
the scale it runs at. Datasets are cached as .npz under `cache_dir()` (not in the repo), keyed
by n, seed, size and a hash of the generating source files.
"""
from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path

import numpy as np

DEFAULT_SIZE = (128, 96)       # (W, H): the robots' camera
VIEWS_PER_WORLD = 8            # camera poses rendered in one random world
CAMERA_HEIGHT = 0.4            # as on the shipped robot (RobotSpec.camera_height)
PROP_ROBOTS = (0, 4)           # robots parked in each world, inclusive range
CLEARANCE = 0.45               # camera distance to any obstacle footprint [m]
_SOURCES = ("edge_training/data.py", "perception/edges.py", "sim/textures.py",
            "sim/world.py", "sim/layout.py")


def cache_dir() -> Path:
    """$TESTBED_CACHE, else $XDG_CACHE_HOME/testbed, else ~/.cache/testbed."""
    env = os.environ.get("TESTBED_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "testbed"


def _source_hash() -> str:
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha1()
    for rel in _SOURCES:
        h.update((root / rel).read_bytes())
    return h.hexdigest()[:10]


def cache_path(n_images: int, seed: int, size=DEFAULT_SIZE) -> Path:
    w, h = size
    return cache_dir() / "edge_data" / f"edges_{_source_hash()}_n{n_images}_s{seed}_{w}x{h}.npz"


# ---------------------------------------------------------------- random worlds

def _random_world(rng: np.random.Generator):
    """A WorldConfig: warehouse (60 %) or small, with its numbers jittered."""
    from testbed import config

    name = "warehouse" if rng.random() < 0.6 else "small"
    data = config.read_yaml(_world_file(name))
    w = data["world"]
    s = w["shelves"]
    s["rows"] = int(rng.integers(max(1, s["rows"] - 1), s["rows"] + 1))
    s["height"] = round(s["height"] * rng.uniform(0.7, 1.2), 3)
    s["depth"] = round(s["depth"] * rng.uniform(0.8, 1.25), 3)
    s["segment"] = round(s["segment"] * rng.uniform(0.5, 1.2), 3)
    s["gap"] = round(rng.uniform(1.2, 2.5), 3)
    s["jitter"] = round(rng.uniform(0.0, 0.5), 3)
    w["wall_height"] = round(rng.uniform(1.8, 3.0), 3)
    w["pillars"] = int(rng.integers(0, 2 * w["pillars"] + 3))
    w["pallets"] = int(rng.integers(0, 9))
    w["targets"]["count"] = int(rng.integers(2, 15))
    w["textures"] = True
    return config.validate(data).world


def _world_file(name: str) -> Path:
    from testbed.worlds_index import world_path

    return Path(world_path(name))


def _free_point(rng, layout, avoid: list[tuple[float, float, float]], margin: float):
    """A point at least `margin` from every footprint and from every (x, y, r) in avoid."""
    from testbed.sim.layout import rect_distance

    w, h = layout.size
    for _ in range(500):
        x, y = rng.uniform(margin, w - margin), rng.uniform(margin, h - margin)
        if (all(rect_distance(x, y, r) >= margin for r in layout.footprints)
                and all(math.hypot(x - ax, y - ay) >= ar for ax, ay, ar in avoid)):
            return float(x), float(y)
    return None


def _rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """R_world_base for yaw about z, then pitch about y, then roll about x."""
    cy, sy, cp, sp, cr, sr = (math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch),
                              math.cos(roll), math.sin(roll))
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return Rz @ Ry @ Rx


def _light_dir(rng) -> list[float]:
    """Direction towards the light: any azimuth, 25 to 85 degrees above the horizon."""
    az, el = rng.uniform(-math.pi, math.pi), math.radians(rng.uniform(25, 85))
    return [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)]


def _render_world(rng, n_views: int, size) -> tuple[list, list]:
    import pybullet as p

    from testbed.assets import urdf_path
    from testbed.config import ConfigError
    from testbed.perception.edges import gt_edges
    from testbed.sensors.camera import RgbdCamera
    from testbed.sensors.rgb_noise import RgbNoise
    from testbed.sensors.settings import CameraConfig, RgbNoiseConfig
    from testbed.sim import layout as layout_mod
    from testbed.sim.quiet import quiet_stdout
    from testbed.sim.world import SimWorld

    for _ in range(20):
        cfg = _random_world(rng)
        try:
            layout = layout_mod.generate(cfg, 1, rng, reserve=1)   # the views the shipped weights learnt from
            break
        except ConfigError:   # a jittered world too cluttered for its targets: draw again
            continue
    else:
        raise RuntimeError("could not generate a random world")
    with quiet_stdout():
        world = SimWorld(cfg, layout, physics_hz=120.0, texture_seed=int(rng.integers(2 ** 31)))
    try:
        avoid = [(x, y, 0.35) for x, y, _ in layout.targets]
        for _ in range(int(rng.integers(PROP_ROBOTS[0], PROP_ROBOTS[1] + 1))):
            xy = _free_point(rng, layout, avoid, 0.5)
            if xy is None:
                continue
            orn = p.getQuaternionFromEuler([0, 0, rng.uniform(-math.pi, math.pi)])
            with quiet_stdout():
                p.loadURDF(urdf_path("diffbot.urdf"), [*xy, 0.08], orn, useFixedBase=True,
                           physicsClientId=world.client)
            avoid.append((*xy, 0.6))
        cam = RgbdCamera(CameraConfig(width=size[0], height=size[1]), world.client)
        rgbs, gts = [], []
        while len(rgbs) < n_views:
            xy = _free_point(rng, layout, avoid, CLEARANCE)
            if xy is None:
                break
            R = _rotation(rng.uniform(-math.pi, math.pi), math.radians(rng.normal(0, 1.0)),
                          math.radians(rng.normal(0, 1.0)))
            cam.light_dir = _light_dir(rng)
            frame = cam.render(np.array([*xy, CAMERA_HEIGHT]), R, 0.0)
            noise = RgbNoise(RgbNoiseConfig(), rng.uniform(0.5, 1.5), rng)
            rgbs.append(noise.apply(frame.rgb))
            gts.append(gt_edges(frame.seg, frame.depth, cam.K))
        return rgbs, gts
    finally:
        world.close()


def generate(n_images: int, seed: int, size=DEFAULT_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """n_images simulated views: (rgb uint8 N,H,W,3 with sensor noise, gt bool N,H,W).
    The same (n_images, seed, size) gives the same arrays."""
    rng = np.random.default_rng(seed)
    rgbs: list[np.ndarray] = []
    gts: list[np.ndarray] = []
    while len(rgbs) < n_images:
        r, g = _render_world(rng, min(VIEWS_PER_WORLD, n_images - len(rgbs)), size)
        rgbs += r
        gts += g
    w, h = size
    return (np.stack(rgbs).reshape(n_images, h, w, 3).astype(np.uint8),
            np.stack(gts).reshape(n_images, h, w).astype(bool))


def load_or_generate(n_images: int, seed: int, size=DEFAULT_SIZE, cache: bool = True,
                     log=None) -> tuple[np.ndarray, np.ndarray]:
    """`generate`, cached as .npz under cache_dir() when cache is true."""
    path = cache_path(n_images, seed, size)
    if cache and path.is_file():
        with np.load(path) as z:
            return z["rgb"], z["gt"]
    if log:
        log(f"generating {n_images} images (seed {seed}, {size[0]}x{size[1]}) -> {path}")
    rgb, gt = generate(n_images, seed, size)
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.npz")
        np.savez_compressed(tmp, rgb=rgb, gt=gt)
        os.replace(tmp, path)
    return rgb, gt
