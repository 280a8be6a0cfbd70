"""Where a box seen cannot be a target to fetch, judged from where it was seen."""
from __future__ import annotations

DETECTION_SLACK_M = 0.2   # a target at the depot clearance may be seen this much nearer
OUTSIDE_MARGIN_M = 0.5    # a box seen this far beyond the walls is a ghost of pose error


def not_a_target_place(agent, xyz) -> str | None:
    """Why a box seen here cannot be a target to fetch, or None. Near the depot it is a
    delivered box (the layout keeps targets world.depot_clearance_m away); beyond the walls it
    is a box seen from a drifted pose, typically a delivered one seen while turning in the
    depot. Without this, realistic robots logged 6 ghost targets each and drove to look."""
    w = agent.cfg.world
    m = max(w.depot_clearance_m - DETECTION_SLACK_M, 0.3)
    x0, y0, x1, y1 = agent.depot
    if x0 - m <= xyz[0] <= x1 + m and y0 - m <= xyz[1] <= y1 + m:
        return "depot"
    if not (-OUTSIDE_MARGIN_M <= xyz[0] <= w.size[0] + OUTSIDE_MARGIN_M
            and -OUTSIDE_MARGIN_M <= xyz[1] <= w.size[1] + OUTSIDE_MARGIN_M):
        return "outside"
    return None
