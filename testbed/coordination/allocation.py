"""Decentralised task allocation with the paper's cost c_ik = alpha*||p_k - p_i|| + beta*busy_i.
Every robot runs the same greedy assignment over what it knows (its own pose, teammates'
last reported poses and busy flags, known unassigned targets) and claims only what that
assignment gives to itself. Ties break by robot id, so equal knowledge gives equal answers."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Candidate:
    robot: int
    xy: tuple[float, float]
    busy: bool


def claim_cost(alpha: float, beta: float, robot_xy, target_xy, busy: bool) -> float:
    return alpha * float(np.hypot(target_xy[0] - robot_xy[0], target_xy[1] - robot_xy[1])) + beta * float(busy)


def my_assignment(me: int, robots: list[Candidate], targets: dict[int, tuple[float, float]],
                  alpha: float, beta: float) -> int | None:
    """The target id this robot should claim, or None. Busy robots are still costed (beta),
    but a robot only claims when it is free itself."""
    pairs = sorted(
        (claim_cost(alpha, beta, r.xy, xy, r.busy), r.robot, tid)
        for r in robots for tid, xy in targets.items())
    taken_r, taken_t = set(), set()
    for _cost, rid, tid in pairs:
        if rid in taken_r or tid in taken_t:
            continue
        taken_r.add(rid)
        taken_t.add(tid)
        if rid == me:
            return tid
    return None
