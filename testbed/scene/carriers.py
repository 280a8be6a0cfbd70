"""Boxes that ride on teammates. A carried box is still a box in view: a teammate's camera that
sees it must match it to the load it is, never take it for a new target to fetch. What a
receiver knows of a carrier: its position (every message's header) and its load (carried in the
receiver's table after the pickup's status message, and named by every heartbeat, which says
whether its target rides on it)."""
from __future__ import annotations

import math

from testbed.types import Status

LOAD_GATE_M = 1.2    # a load sits on its carrier (a dropped one 0.6 m behind): body radius, box, slack
MAX_AGE_S = 3.0      # a header older than this is stretched by at most this much travel


def load_of(know, j: int, mate):
    """Teammate j's load as my table has it, or None: the entity in my table it carries (the
    pickup's status message), else the target its heartbeat says it carries."""
    objs = know.objects
    for e in objs.entities.values():
        if e.claimer == j and e.status == Status.CARRIED:
            return e
    if mate.carrying and mate.target >= 0:
        return objs.get(mate.target)
    return None


def carried_load(know, me: int, label: str, xy, t: float, max_speed: float) -> int | None:
    """The id of a teammate's load that a box of `label` seen at xy is, or None: the nearest
    carrier with a load of that label within LOAD_GATE_M of its last known position, widened by
    how far it may have driven since. A box matching an entity on the floor is that box."""
    for e in know.objects.entities.values():
        if e.label == label and e.status < Status.CARRIED and e.id not in know.objects.gone \
                and math.dist((e.x, e.y), xy[:2]) <= know.objects.gate:
            return None   # a box on the floor I know of, next to a passing carrier
    best, best_d = None, math.inf
    for j, mate in know.teammates.items():
        if j == me:
            continue
        load = load_of(know, j, mate)
        if load is None or load.label != label:
            continue
        d = math.dist(mate.xy, xy[:2])
        gate = LOAD_GATE_M + max_speed * min(max(t - mate.stamp, 0.0), MAX_AGE_S)
        if d <= gate and d < best_d:
            best, best_d = load.id, d
    return best
