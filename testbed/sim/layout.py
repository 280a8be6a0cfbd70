"""Procedural world layout: shelves, pillars, pallets, targets and start poses from a
WorldConfig and a seed. Pure numpy, no simulator: the same seed gives the same layout."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from testbed.config import Box, ConfigError, Pose2D, WorldConfig

START_SPACING = 0.9
# The largest team the config allows (run.robots). The start area of a team this size is kept
# clear of clutter and targets whatever the team, so a seed gives the same task at every size.
MAX_TEAM = 12


@dataclass
class Layout:
    size: tuple[float, float]
    depot: tuple[float, float, float, float]
    boxes: list[Box]                              # every static box obstacle, walls excluded
    footprints: list[tuple[float, float, float, float]]  # xmin, ymin, xmax, ymax of all obstacles
    targets: list[tuple[float, float, str]]       # x, y, label
    starts: list[Pose2D] = field(default_factory=list)


def box_rect(b: Box) -> tuple[float, float, float, float]:
    return (b.x - b.sx / 2, b.y - b.sy / 2, b.x + b.sx / 2, b.y + b.sy / 2)


def rect_distance(x: float, y: float, r: tuple[float, float, float, float]) -> float:
    """Distance from a point to an axis-aligned rectangle (0 inside)."""
    dx = max(r[0] - x, 0.0, x - r[2])
    dy = max(r[1] - y, 0.0, y - r[3])
    return float(np.hypot(dx, dy))


def _clear(x: float, y: float, rects, margin: float) -> bool:
    return all(rect_distance(x, y, r) >= margin for r in rects)


def _shelves(cfg: WorldConfig, rng: np.random.Generator) -> list[Box]:
    s = cfg.shelves
    boxes = []
    for i in range(s.rows):
        y = s.y0 + i * s.spacing
        x = s.x0
        while x + 1.0 <= s.x1:
            length = min(s.segment, s.x1 - x)
            jx = rng.uniform(-s.jitter, s.jitter) if s.jitter else 0.0
            jy = rng.uniform(-s.jitter, s.jitter) * 0.3 if s.jitter else 0.0
            boxes.append(Box(x=x + length / 2 + jx, y=y + jy, sx=length, sy=s.depth,
                             height=s.height, kind="shelf"))
            x += length + s.gap
    return boxes


def _scatter(n: int, size_xy, height, kind, cfg, rng, rects, margin, keep_out) -> list[Box]:
    w, h = cfg.size
    out = []
    for _ in range(n):
        for _attempt in range(200):
            x, y = rng.uniform(1.0, w - 1.0), rng.uniform(1.0, h - 1.0)
            if _clear(x, y, rects + keep_out, margin + max(size_xy) / 2):
                b = Box(x=x, y=y, sx=size_xy[0], sy=size_xy[1], height=height, kind=kind)
                out.append(b)
                rects.append(box_rect(b))
                break
    return out


def default_starts(cfg: WorldConfig, n: int) -> list[Pose2D]:
    """A column of robots just above the depot, two abreast, facing +x."""
    x0, _, x1, y1 = cfg.depot
    cx = (x0 + x1) / 2
    return [Pose2D(x=cx + (i % 2 - 0.5) * START_SPACING, y=y1 + 0.8 + (i // 2) * START_SPACING, yaw=0.0)
            for i in range(n)]


def generate(cfg: WorldConfig, n_robots: int, rng: np.random.Generator, reserve: int = MAX_TEAM) -> Layout:
    """The layout of a seed. The start area of `reserve` robots (default the largest team) is
    kept free of clutter and targets, so n_robots up to it moves no obstacle and no target."""
    w, h = cfg.size
    boxes = list(cfg.boxes) + _shelves(cfg, rng)
    rects = [box_rect(b) for b in boxes] + [
        (m.x - m.footprint[0] / 2, m.y - m.footprint[1] / 2,
         m.x + m.footprint[0] / 2, m.y + m.footprint[1] / 2) for m in cfg.models]
    reserved = list(cfg.starts) if cfg.starts else default_starts(cfg, max(reserve, n_robots))
    starts = reserved[:n_robots]
    for s in starts:
        if not (0.3 < s.x < w - 0.3 and 0.3 < s.y < h - 0.3):
            raise ConfigError(f"start pose ({s.x:.2f}, {s.y:.2f}) lies outside the boundary")
        if not _clear(s.x, s.y, rects, 0.35):
            raise ConfigError(f"start pose ({s.x:.2f}, {s.y:.2f}) lies inside an obstacle")
    # keep the depot and the start area of the largest team free of random clutter: the team
    # size must not move obstacles or targets
    keep_out = [cfg.depot] + [(s.x - 1, s.y - 1, s.x + 1, s.y + 1) for s in reserved]
    boxes += _scatter(cfg.pillars, (0.4, 0.4), cfg.wall_height, "pillar", cfg, rng, rects, 1.2, keep_out)
    boxes += _scatter(cfg.pallets, (1.2, 1.0), 0.3, "pallet", cfg, rng, rects, 1.2, keep_out)

    t = cfg.targets
    targets = []
    labels = t.labels or ["target"]
    if t.fixed:
        for i, (x, y) in enumerate(t.fixed):
            if not _clear(x, y, rects, t.size / 2):
                raise ConfigError(f"target at ({x:.2f}, {y:.2f}) lies inside an obstacle")
            targets.append((float(x), float(y), labels[i % len(labels)]))
    else:
        rx0, ry0, rx1, ry1 = t.region if any(t.region) else (0.0, 0.0, w, h)
        if not (0 <= rx0 < rx1 <= w and 0 <= ry0 < ry1 <= h):
            raise ConfigError("targets.region must lie inside the boundary")
        placed: list[tuple[float, float, float, float]] = []
        for i in range(t.count):
            for _attempt in range(500):
                x = rng.uniform(max(rx0, 0.6), min(rx1, w - 0.6))
                y = rng.uniform(max(ry0, 0.6), min(ry1, h - 0.6))
                if (_clear(x, y, rects + placed, t.clearance + t.size / 2)
                        and _clear(x, y, keep_out, cfg.depot_clearance_m)):
                    targets.append((float(x), float(y), labels[i % len(labels)]))
                    placed.append((x - 0.5, y - 0.5, x + 0.5, y + 0.5))
                    break
            else:
                raise ConfigError(f"could not place target {i + 1} of {t.count}: region too cluttered")
    footprints = [box_rect(b) for b in boxes] + [
        (m.x - m.footprint[0] / 2, m.y - m.footprint[1] / 2,
         m.x + m.footprint[0] / 2, m.y + m.footprint[1] / 2) for m in cfg.models]
    return Layout(size=(w, h), depot=cfg.depot, boxes=boxes, footprints=footprints,
                  targets=targets, starts=starts)
