"""Manhattan-world heading: a prior that the building's walls, shelves, pillars and pallets
run along two perpendicular map axes (the "Manhattan world" assumption of Coughlan and
Yuille, used for heading in indoor visual odometry and SLAM). The dominant direction of the
straight structure seen in one depth frame then fixes the robot's heading modulo 90 degrees:
an absolute heading measurement that does not drift, unlike KISS-ICP's local map, which drifts
with the robot.

Two things make it safe to use:
- only frames whose wall pieces agree strongly and are numerous are measurements (a few
  pieces seen obliquely, or a frame of clutter, can agree with each other on a wrong
  direction; measured on 11,770 frames of a 4-robot warehouse mission, strength 0.85 or
  more: with 40 pieces or more no frame was off by more than 4.5 degrees, without that
  limit 0.6 % were off by 10 degrees or more, up to 37);
- when the filter's own gate refuses the measurement, it is not thrown away for good: several
  refused frames in a row that agree with each other on where the axes are mean that the
  filter's heading is what is wrong (a shove, slip in a turn), so the heading variance is
  widened until the measurement fits and the update is made.
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

QUARTER = math.pi / 2


def quarter_wrap(a):
    """An angle (or an array of them) folded into [-pi/4, pi/4): what is left modulo 90 degrees."""
    return (a + math.pi / 4) % QUARTER - math.pi / 4


def manhattan_angle(normals, linearity) -> tuple[float, float]:
    """Dominant surface direction modulo 90 degrees, in the cloud's frame: (phi, strength).
    phi in [-pi/4, pi/4) is the angle of the walls' normals folded onto one quadrant (the
    circular mean of 4 x the normal angles, over 4); strength in [0, 1] is how well the
    normals agree on it (1: every wall is parallel or perpendicular to the others)."""
    a = 4.0 * np.arctan2(normals[:, 1], normals[:, 0])
    w = linearity / max(linearity.sum(), 1e-12)
    c, s = float(w @ np.cos(a)), float(w @ np.sin(a))
    return math.atan2(s, c) / 4.0, math.hypot(c, s)


def wall_manhattan(normals, linearity, min_linearity: float = 0.9,
                   trim_rad: float = math.radians(10)) -> tuple[float, float, int]:
    """Manhattan direction of the neighbourhoods that lie on one straight wall (linearity above
    min_linearity): (phi, strength, pieces). phi is refined on the pieces within trim_rad
    (modulo 90 degrees) of the first estimate, so that pieces bent round a corner or on
    clutter do not pull it; strength and pieces count every wall piece."""
    wall = (linearity > min_linearity).astype(float)
    phi, strength = manhattan_angle(normals, wall)
    off = quarter_wrap(np.arctan2(normals[:, 1], normals[:, 0]) - phi)
    inliers = wall * (np.abs(off) < trim_rad)
    if inliers.sum() > 0:
        phi = manhattan_angle(normals, inliers)[0]
    return phi, strength, int(wall.sum())


class ManhattanHeading:
    """Turns per-frame (phi, strength, pieces) into heading updates of a PoseEKF."""

    def __init__(self, cfg):
        self.cfg = cfg
        self._refused: deque[float] = deque(maxlen=cfg.manhattan_confirm_frames)

    def usable(self, manhattan) -> bool:
        c = self.cfg
        return (manhattan is not None and manhattan[1] >= c.manhattan_min_strength
                and manhattan[2] >= c.manhattan_min_pieces)

    def update(self, ekf, manhattan) -> bool:
        """Heading update from one frame's wall direction; True when the filter took it."""
        if not self.usable(manhattan):
            return False
        c = self.cfg
        phi, yaw = manhattan[0], ekf.pose[2]
        axes = quarter_wrap(phi + yaw)   # where the walls' axes lie in the estimated map frame
        z = yaw - axes                   # the heading that puts them on the map axes
        if abs(axes) > c.manhattan_max_correction_rad:
            self._refused.clear()        # too near the 45 degree ambiguity to tell the axis
            return False
        var = c.manhattan_sigma_rad ** 2
        if ekf.update_heading(z, var):
            self._refused.clear()
            return True
        self._refused.append(axes)
        if len(self._refused) < self._refused.maxlen or _spread(self._refused) > c.manhattan_confirm_tol_rad:
            return False
        # Several frames in a row agree on the axes and the filter refused all of them: it is
        # the filter's heading that is off. Widen its variance to take the correction.
        self._refused.clear()
        ekf.inflate_heading(axes ** 2)
        return ekf.update_heading(z, var)


def _spread(axes) -> float:
    """Largest distance (modulo 90 degrees) of the folded axis angles from their mean."""
    a = 4.0 * np.asarray(axes)
    mean = math.atan2(np.sin(a).mean(), np.cos(a).mean()) / 4.0
    return max(abs(quarter_wrap(x - mean)) for x in axes)
