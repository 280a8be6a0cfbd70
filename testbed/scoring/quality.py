"""Shared-scene quality scored against ground truth (pure functions, for the episode's metrics).

Positions a robot holds are in its *estimated* frame; they are compared with the true world
frame on purpose: the error then contains the robot's drift and any misalignment of what it
fused from teammates, which is what the robot acts on.

Choices:
- Objects: only entities with status <= max_status (default CLAIMED) are scored. The true
  targets given are where the targets rest; a carried entity follows its carrier and a
  delivered one sits at the depot, so scoring those against the resting place would count
  transport as error. Each entity is matched to its nearest true target of the same label
  within `gate` (many entities may match one target: that is what a duplicate is); entities
  with no such target are false positives and do not enter the error.
- Edges: the true outline is the perimeter of every obstacle footprint and of the boundary,
  rasterised at the scoring cell. Both sets are dilated by one cell (3x3) before the IoU, so an
  edge one cell off its true place still counts: the tolerance covers rasterisation and a
  cell of position error, not drift beyond it.
- Fitted errors (`anchor_error_fitted_m`, `object_error_fitted_m`): the same errors after
  the one rigid planar motion (x, y, yaw) that best lays the robot's scene onto the true
  surfaces. A robot's frame has drifted from the world's as a whole; that common offset is
  the gauge of its own map, which no fusion can remove and which planning does not mind
  (the robot plans in the same frame). What is left is how well the parts of the scene,
  its own and its teammates', agree with each other: what cross-robot alignment is for. It
  is the map analogue of an ATE taken after a rigid alignment (Horn/Umeyama), as SLAM
  evaluations do; the plain errors above keep the drift in.
- Pursuits: every (step, true target) with two or more robots in state "fetch" whose target
  corresponds to it counts once.
"""
from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping

import numpy as np
from scipy import ndimage

from testbed.geometry import apply_se2, se2_about
from testbed.perception.anchors import surface_distance
from testbed.sim.layout import Layout
from testbed.types import Entity, Status

# Scoring walls are thick: nothing lies beyond the boundary, so an anchor that drifted past a
# wall's inner face is scored by its distance to that face (the real 0.2 m wall would score a
# point 0.3 m past it by its distance to the wall's outer face).
WALL_THICKNESS_M = 10.0


def obstacle_boxes(layout: Layout, wall_height: float = 2.5) -> np.ndarray:
    """(xmin, ymin, zmin, xmax, ymax, zmax) of every obstacle and the 4 boundary walls (inner
    faces on the boundary, see WALL_THICKNESS_M). Footprints that are not boxes (user models)
    are taken as wall_height tall."""
    w, h = layout.size
    t = WALL_THICKNESS_M
    rows = [(b.x - b.sx / 2, b.y - b.sy / 2, 0.0, b.x + b.sx / 2, b.y + b.sy / 2, b.height)
            for b in layout.boxes]
    rows += [(x0, y0, 0.0, x1, y1, wall_height) for x0, y0, x1, y1 in layout.footprints[len(layout.boxes):]]
    rows += [(-t, -t, 0.0, w + t, 0.0, wall_height), (-t, h, 0.0, w + t, h + t, wall_height),
             (-t, -t, 0.0, 0.0, h + t, wall_height), (w, -t, 0.0, w + t, h + t, wall_height)]
    return np.array(rows, dtype=np.float64)


def anchor_error_m(points: np.ndarray, layout: Layout, wall_height: float = 2.5) -> float:
    """Median distance of the anchors to the nearest true obstacle surface (walls included,
    floor excluded: anchors are cut above it); NaN without anchors."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(P) == 0:
        return float("nan")
    return float(np.median(surface_distance(P, obstacle_boxes(layout, wall_height))))


FIT_SAMPLES = 4000      # anchors used to find the fit (evenly spaced through the scene)
FIT_TRUNCATE_M = 0.5    # distances beyond this count as this much in the fit (outliers)
FIT_CELL_M = 0.05       # the fit looks distances up in a field of the true outlines this fine


def scene_fit(points: np.ndarray, layout: Layout) -> np.ndarray:
    """(dx, dy, dyaw, cx, cy): the planar rigid motion, a rotation by dyaw about (cx, cy)
    followed by (dx, dy), that minimises the anchors' truncated mean distance to the true
    surfaces. Deterministic (Powell from the identity); the identity without anchors."""
    from scipy.optimize import minimize

    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(P) == 0:
        return np.zeros(5)
    P = P[np.linspace(0, len(P) - 1, min(len(P), FIT_SAMPLES)).astype(np.int64)]
    c = P[:, :2].mean(axis=0)
    field, lo = _outline_distance_field(layout)

    def cost(q):
        # planar distance to the nearest true outline: walls and faces are vertical, so it is
        # the surface distance but for shelf tops, and a lookup instead of a box test per
        # anchor (the exact test made the fit cost 2 s a robot)
        moved = apply_fit(P, np.array([q[0], q[1], q[2], c[0], c[1]]))[:, :2]
        ij = ((moved - lo) / FIT_CELL_M).T
        d = ndimage.map_coordinates(field, ij, order=1, mode="nearest")
        return float(np.minimum(d, FIT_TRUNCATE_M).mean())

    q = minimize(cost, np.zeros(3), method="Powell",
                 options={"xtol": 1e-3, "ftol": 1e-5, "maxfev": 600}).x
    return np.array([q[0], q[1], q[2], c[0], c[1]])


def _outline_distance_field(layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    """Distance [m] from each FIT_CELL_M cell to the nearest true outline (obstacle
    footprints and the boundary), over the world plus a margin, and the field's origin."""
    margin = 2 * FIT_TRUNCATE_M
    lo = np.array([-margin, -margin])
    shape = tuple(int(np.ceil((s + 2 * margin) / FIT_CELL_M)) + 1 for s in layout.size)
    ij = np.floor((_outline_points(true_outline(layout), FIT_CELL_M / 2) - lo) / FIT_CELL_M).astype(np.int64)
    free = np.ones(shape, bool)
    free[ij[:, 0], ij[:, 1]] = False
    return ndimage.distance_transform_edt(free) * FIT_CELL_M, lo


def apply_fit(xyz: np.ndarray, fit: np.ndarray) -> np.ndarray:
    """Points (N x 2 or N x 3) moved by a scene_fit; z unchanged."""
    out = np.array(xyz, dtype=np.float64, copy=True)
    out[:, :2] = apply_se2(se2_about(fit[:3], fit[3:]), out[:, :2])
    return out


def fitted_errors(points, entities, true_targets, layout: Layout, wall_height: float = 2.5) -> dict:
    """anchor_error_fitted_m and object_error_fitted_m of one robot's scene (see above)."""
    fit = scene_fit(points, layout)
    ents = list(entities)
    moved = apply_fit(np.array([(e.x, e.y) for e in ents]).reshape(-1, 2), fit)
    ents = [copy.copy(e) for e in ents]
    for e, (x, y) in zip(ents, moved):
        e.x, e.y = float(x), float(y)
    return {"anchor_error_fitted_m": anchor_error_m(apply_fit(points, fit), layout, wall_height),
            "object_error_fitted_m": object_error_m(ents, true_targets)}


def _match(entities: Iterable[Entity], true_targets, gate: float, max_status: Status):
    """(index of the matched true target, distance) per scored entity; -1 when none."""
    ents = [e for e in entities if e.status <= max_status]
    if not ents or len(true_targets) == 0:
        return np.full(len(ents), -1), np.full(len(ents), np.inf)
    txy = np.array([(x, y) for x, y, _ in true_targets], dtype=np.float64)
    tlab = np.array([lab for _, _, lab in true_targets])
    exy = np.array([(e.x, e.y) for e in ents], dtype=np.float64)
    elab = np.array([e.label for e in ents])
    d = np.linalg.norm(exy[:, None] - txy[None], axis=2)
    d[elab[:, None] != tlab[None]] = np.inf
    best = d.argmin(axis=1)
    dist = d[np.arange(len(ents)), best]
    return np.where(dist <= gate, best, -1), dist


def object_error_m(entities: Iterable[Entity], true_targets, gate: float = 1.5,
                   max_status: Status = Status.CLAIMED) -> float:
    """Median position error of the scored entities matched to a true target (x, y, label);
    NaN when none matches."""
    idx, dist = _match(entities, true_targets, gate, max_status)
    hit = idx >= 0
    return float(np.median(dist[hit])) if hit.any() else float("nan")


def duplicate_entities(entities: Iterable[Entity], true_targets, gate: float = 1.5,
                       max_status: Status = Status.CLAIMED, carried=()) -> int:
    """Number of true targets held as two or more scored entities at once. carried: (x, y,
    label) where targets ride on robots now; a scored entity that matches no target's resting
    place but one of those is a phantom of a load (the carrier holds it as carried), and each
    load so held counts as a duplicate too."""
    ents = [e for e in entities if e.status <= max_status]
    idx, _ = _match(ents, true_targets, gate, max_status)
    counts = np.bincount(idx[idx >= 0], minlength=len(true_targets))
    stray = [e for e, k in zip(ents, idx) if k < 0]
    loads, _ = _match(stray, list(carried), gate, max_status)
    return int((counts >= 2).sum()) + len(set(loads[loads >= 0].tolist()))


def _outline_points(rects, cell: float) -> np.ndarray:
    """Points every half cell along the perimeters of the rectangles."""
    out = []
    for x0, y0, x1, y1 in rects:
        for (ax, ay), (bx, by) in [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)),
                                   ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))]:
            n = max(int(np.ceil(np.hypot(bx - ax, by - ay) / (cell / 2))), 1) + 1
            s = np.linspace(0.0, 1.0, n)
            out.append(np.column_stack([ax + s * (bx - ax), ay + s * (by - ay)]))
    return np.concatenate(out) if out else np.zeros((0, 2))


def true_outline(layout: Layout) -> list[tuple[float, float, float, float]]:
    """Rectangles whose perimeters are the true edges: obstacle footprints and the boundary."""
    w, h = layout.size
    return list(layout.footprints) + [(0.0, 0.0, w, h)]


def edge_iou(edge_cells_xy: np.ndarray, layout: Layout, cell: float = 0.05) -> float:
    """IoU of the edge cells and the true outline, both rasterised at `cell` and dilated by
    one cell (3x3) first; 1.0 when both are empty."""
    pred = np.asarray(edge_cells_xy, dtype=np.float64).reshape(-1, 2)
    truth = _outline_points(true_outline(layout), cell)
    # cells of one grid anchored at the world origin, so a cell centre maps to its own cell
    ij_pred, ij_truth = (np.floor(p / cell).astype(np.int64) for p in (pred, truth))
    lo = np.concatenate([ij_pred, ij_truth]).min(axis=0) - 1
    shape = tuple(np.concatenate([ij_pred, ij_truth]).max(axis=0) - lo + 2)

    def raster(ij):
        m = np.zeros(shape, bool)
        m[ij[:, 0] - lo[0], ij[:, 1] - lo[1]] = True
        return ndimage.binary_dilation(m, np.ones((3, 3), bool))

    a, b = raster(ij_pred), raster(ij_truth)
    union = (a | b).sum()
    return float((a & b).sum() / union) if union else 1.0


def phantom_pursuit(state: str, truth: int, on_floor) -> bool:
    """A robot fetching an entity that is no free target: none at all (truth -1), or one that
    is carried or delivered now."""
    return state == "fetch" and (truth < 0 or not bool(on_floor[truth]))


def duplicate_pursuits(trace_columns: Mapping) -> int:
    """(step, true target) pairs with two or more robots in state "fetch" pursuing it, from
    per-step rows with columns step, state and target_truth (-1: no true target)."""
    step = np.asarray(trace_columns["step"], dtype=np.int64)
    state = np.asarray(trace_columns["state"]).astype(str)
    truth = np.asarray(trace_columns["target_truth"], dtype=np.int64)
    sel = (state == "fetch") & (truth >= 0)
    if not sel.any():
        return 0
    _, counts = np.unique(np.stack([step[sel], truth[sel]], axis=1), axis=0, return_counts=True)
    return int((counts >= 2).sum())
