"""Scoring of target detections against ground truth, for the metrics only (the robots never
see any of this).

Per camera frame of each robot, a true target is *visible within range* when
- it is on the floor: carried targets (in a gripper) and delivered ones (in the depot) are
  not scored;
- its centre is at most `range_m` (3 m) from the camera, horizontally, and at least
  `min_range_m`: the episode passes the depth camera's minimum range plus half a box, nearer
  than which the box's near face has no valid depth (this happens only at the moment of
  pickup, with the box right under the camera);
- at least MIN_VISIBLE_PIXELS of its pixels show in the segmentation mask, i.e. unoccluded
  and inside the image (a whole box at 3 m covers about 25-40 pixels of the 128 x 96 image;
  the threshold scales with the image area). The mask is ground truth, read here only.

Matching: detections are in the robot's estimated frame. For matching they are moved into
the true frame (the estimated robot pose swapped for the true one), so that localisation
error does not turn into missed detections. Per frame and label, the nearest pairs within
GATE_M are matched one to one, against every target. A false positive is a detection that is
no free target: one matching no target of its label, or one matching a carried or delivered
target (the detections scored are those the robot keeps as targets to fetch, after it has
matched boxes riding on teammates to their loads and left out the depot's).

Figures: recall = matched / visible (target-frames within range); the median 3-D position
error of the matched ones against the true box centre, both as the robot has it (estimated
frame: localisation error included) and of the detector alone (pose swapped).
"""
from __future__ import annotations

import math

import numpy as np

RANGE_M = 3.0
MIN_VISIBLE_PIXELS = 10     # at 128 x 96; scaled with the image area
REFERENCE_PIXELS = 128 * 96
GATE_M = 0.5                # two box sizes


def _to_true_frame(xyz: np.ndarray, est_pose, true_pose) -> np.ndarray:
    """A point in the estimated frame, re-expressed with the true robot pose."""
    xe, ye, te = est_pose
    xt, yt, tt = true_pose
    dx, dy = xyz[0] - xe, xyz[1] - ye
    c, s = math.cos(te), math.sin(te)
    lx, ly = c * dx + s * dy, -s * dx + c * dy          # robot frame
    c, s = math.cos(tt), math.sin(tt)
    return np.array([xt + c * lx - s * ly, yt + s * lx + c * ly, xyz[2]])


class DetectionScore:
    def __init__(self, target_ids, labels, range_m: float = RANGE_M, min_range_m: float = 0.0,
                 min_pixels: int = MIN_VISIBLE_PIXELS, gate_m: float = GATE_M):
        self.target_ids = np.asarray(target_ids)
        self.labels = list(labels)
        self.range_m, self.min_range_m = float(range_m), float(min_range_m)
        self.min_pixels, self.gate_m = int(min_pixels), float(gate_m)
        self.frames = self.visible = self.matched = self.false_positives = 0
        self.errors: list[float] = []          # estimated frame, against the true centre
        self.errors_local: list[float] = []    # detector alone (true pose)
        self.misses: list[tuple[float, int]] = []   # (range, pixels) of visible targets missed

    def add(self, seg: np.ndarray, eye, positions: np.ndarray, on_floor: np.ndarray,
            detections, est_pose, true_pose) -> None:
        """One camera frame: mask, camera position (world), true target centres (T x 3), which
        targets are on the floor, the detections (estimated frame) and both robot poses."""
        self.frames += 1
        min_px = max(1, round(self.min_pixels * seg.size / REFERENCE_PIXELS))
        ids, counts = np.unique(seg, return_counts=True)
        pixels = dict(zip(ids.tolist(), counts.tolist()))
        rng = np.hypot(positions[:, 0] - eye[0], positions[:, 1] - eye[1])
        n_px = np.array([pixels.get(int(t), 0) for t in self.target_ids])
        visible = on_floor & (rng <= self.range_m) & (rng >= self.min_range_m) & (n_px >= min_px)
        found = [_to_true_frame(np.asarray(d.xyz, float), est_pose, true_pose) for d in detections]
        # candidate pairs (distance, detection, target) within the gate, nearest first
        pairs = sorted((float(np.linalg.norm(p - positions[k])), j, k)
                       for j, (d, p) in enumerate(zip(detections, found))
                       for k in range(len(positions)) if self.labels[k] == d.label)
        used_d, used_t = set(), set()
        for dist, j, k in pairs:
            if dist > self.gate_m or j in used_d or k in used_t:
                continue
            used_d.add(j), used_t.add(k)
            if visible[k]:
                self.matched += 1
                self.errors_local.append(dist)
                self.errors.append(float(np.linalg.norm(np.asarray(detections[j].xyz, float) - positions[k])))
            elif not on_floor[k]:
                self.false_positives += 1   # a load or a delivered box taken for a target
        self.false_positives += len(detections) - len(used_d)
        self.visible += int(visible.sum())
        self.misses += [(float(rng[k]), int(n_px[k])) for k in np.flatnonzero(visible) if k not in used_t]

    def metrics(self) -> dict:
        def med(v):
            return float(np.median(v)) if v else None

        return {
            "detection_frames": self.frames,
            "detection_visible_3m": self.visible,
            "detection_recall_3m": self.matched / self.visible if self.visible else None,
            "detection_median_error_m": med(self.errors),
            "detection_median_error_local_m": med(self.errors_local),
            "detection_false_positives": self.false_positives,
        }
