"""Scoring an episode against ground truth: what the loop tallies as it runs (distance, the step
each target was found and delivered, the true and estimated paths) and the metrics dictionary
assembled at the end. Nothing here feeds back into the robots."""
from __future__ import annotations

import math

import numpy as np

from testbed.history import Rows
from testbed.scoring.stuck import StuckSpells

DISCOVERY_GATE_M = 1.5   # a realistic detection this close to a true target found it


def median(values) -> float | None:
    vals = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.median(vals)) if vals else None


class Tally:
    def __init__(self, start_xy: np.ndarray, n_targets: int):
        self.discovered_step = [-1] * n_targets
        self.delivered_step = [-1] * n_targets
        self.distance = np.zeros(len(start_xy))
        self.prev_xy = start_xy
        self.true_paths = [Rows(2) for _ in start_xy]
        self.est_paths = [Rows(2) for _ in start_xy]
        self.spells = StuckSpells(len(start_xy))
        self.phantom_pursuits = 0   # robot-steps fetching an entity that is no free target
        for xy, true_path, est_path in zip(start_xy, self.true_paths, self.est_paths):
            true_path.append(*xy)
            est_path.append(*xy)

    def moved(self, xy: np.ndarray) -> None:
        """The robots' true positions after a control tick."""
        self.distance += np.hypot(*(xy - self.prev_xy).T)
        self.prev_xy = xy

    def discovered(self, dets, step: int, truth: np.ndarray, labels) -> None:
        """Which true target each detection found (its truth index, or the nearest of its label
        within DISCOVERY_GATE_M for a realistic one)."""
        for d in dets:
            k = d.truth
            if k < 0:
                gap = np.hypot(truth[:, 0] - d.xyz[0], truth[:, 1] - d.xyz[1])
                same = np.array([lb == d.label for lb in labels])
                gap[~same] = np.inf
                k = int(np.argmin(gap)) if gap.size and gap.min() < DISCOVERY_GATE_M else -1
            if k >= 0 and self.discovered_step[k] < 0:
                self.discovered_step[k] = step

    def found(self) -> int:
        return sum(s >= 0 for s in self.discovered_step)


def truth_of(agent, layout) -> int:
    """The true target (index) the robot's target entity stands for, -1 none."""
    e = agent.know.objects.get(agent.target) if agent.target is not None else None
    if e is None:
        return -1
    best, best_d = -1, DISCOVERY_GATE_M
    for k, (x, y, label) in enumerate(layout.targets):
        d = math.hypot(e.x - x, e.y - y)
        if label == e.label and d < best_d:
            best, best_d = k, d
    return best


def scene_metrics(ep) -> dict:
    from testbed.scoring import quality, trace_checks

    truth, layout = ep.layout.targets, ep.layout
    now = ep.world.target_positions()
    carried = [(now[k][0], now[k][1], truth[k][2]) for k in range(len(truth)) if ep.carry.state[k] == "carried"]
    wall = ep.cfg.world.wall_height
    ents = [list(a.know.objects.entities.values()) for a in ep.agents]
    out = {
        "object_error_m": median([quality.object_error_m(e, truth) for e in ents]),
        "duplicate_entities": int(max(quality.duplicate_entities(e, truth, carried=carried) for e in ents)),
        "duplicate_pursuits": int(ep.trace.totals()["duplicate_pursuits"]),
        **trace_checks.trace_metrics(ep.entity_log.metric_columns()),
    }
    scenes = [(a.know.scene, ents[i]) for i, a in enumerate(ep.agents) if a.know.scene is not None]
    if scenes:
        scored = [(s.anchors()[0], e) for s, e in scenes if len(s.anchors()[0])]
        out["anchor_error_m"] = median([quality.anchor_error_m(p, layout, wall) for p, e in scored])
        fitted = [quality.fitted_errors(p, e, truth, layout, wall) for p, e in scored]
        for k in ("anchor_error_fitted_m", "object_error_fitted_m"):
            out[k] = median([f[k] for f in fitted])
        out["edge_iou"] = median([quality.edge_iou(s.edge_cells(), layout, ep.cfg.scene.edge_cell_m)
                                  for s, _ in scenes])
        if scenes[0][0].relocalizer is not None:   # cooperative localization (scene/relocalize.py)
            out["position_fixes_by_robot"] = [s.relocalizer.accepted for s, _ in scenes]
            # how far each fix's measurement was from the true position (a wrong fix is one
            # that registered a view at a wrong offset, e.g. on repeating structure)
            out["position_fix_error_median_m"] = median(ep.fix_errors)
            out["position_fix_error_max_m"] = max(ep.fix_errors) if ep.fix_errors else None
    return out


def ate_metrics(sensing) -> dict:
    per = [s.ate() for s in sensing]
    if not per or not per[0]:
        return {}
    out = {}
    for k in ("ekf", "odom", "dead_reckoning", "icp"):
        vals = [p[k] for p in per]
        out[f"ate_{k}_m"] = float(np.sqrt(np.mean(np.square(vals))))
        out[f"ate_{k}_m_by_robot"] = vals
    return out


def episode_metrics(ep, tally: Tally, steps: int, t: float, wall: float) -> dict:
    cfg = ep.cfg
    n = len(ep.world.target_ids)
    delivered = ep.carry.delivered_count
    lat = [d - s for s, d in zip(tally.discovered_step, tally.delivered_step) if s >= 0 and d >= 0]
    return {
        "world": cfg.world.name, "mode": cfg.run.mode, "perception": cfg.perception.mode,
        "robots": cfg.run.robots, "seed": cfg.run.seed,
        "completed": delivered == n, "steps": steps, "sim_time_s": round(t, 6),
        "targets_total": n, "targets_delivered": delivered,
        "distance_m": float(tally.distance.sum()), "distance_m_by_robot": [float(x) for x in tally.distance],
        **ep.mode.comm_metrics(),
        "discovery_step": tally.discovered_step, "delivery_step": tally.delivered_step,
        "discovery_to_delivery_steps": float(np.median(lat)) if lat else None,
        "explored_fraction": float(np.mean([a.know.grid.explored_fraction() for a in ep.agents])),
        **ate_metrics(ep.sensing),
        **scene_metrics(ep),
        **ep.det_score.metrics(),
        **tally.spells.metrics(),
        "phantom_pursuits": tally.phantom_pursuits,
        "wall_s": wall,
    }
