"""Checks over a whole episode's entity log (entities.parquet; see entity_log.py), as pure
functions of its columns: step, robot, status, truth (-1: no true target).

Both follow the *true target*, not the entity id: one target may be known under several ids
(a duplicate, until a merge makes one an alias of the other), so what a robot holds for a
target at a step is taken over all of its entities of that target.

- status_regressions: (robot, true target) pairs whose status ever goes backwards, the status
  at a step being the maximum over the robot's entities of that target. Steps at which the
  robot holds no entity of the target are skipped (absence is not a status).
- max_duplicate_lifetime_steps: the longest stretch of consecutive steps during which one robot
  held two or more live entities of one true target: not delivered, and not known to be gone
  (the robot looked there and found nothing; column `gone`, False when the log has none). A stretch starts at the
  step the second entity is in the table, i.e. once both reports have been received.
- object_error_mission_m: the median, over every step and robot, of the position error (column
  `error`) of each entity a robot could still act on: not yet carried (status claimed at most),
  not known to be gone, standing for a true target. The end-of-episode `object_error_m`
  scores the few entities left open at the end, which are mostly stale copies; this one
  scores what the team believed about the targets while it worked. NaN with no such row.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from testbed.types import Status



def _groups(columns: Mapping, keep: np.ndarray | None = None):
    """Rows with a true target, sorted by (robot, truth, step); returns the sorted robot, truth,
    step and status arrays."""
    robot = np.asarray(columns["robot"], dtype=np.int64)
    truth = np.asarray(columns["truth"], dtype=np.int64)
    step = np.asarray(columns["step"], dtype=np.int64)
    status = np.asarray(columns["status"], dtype=np.int64)
    sel = truth >= 0
    if keep is not None:
        sel &= keep
    robot, truth, step, status = robot[sel], truth[sel], step[sel], status[sel]
    order = np.lexsort((step, truth, robot))
    return robot[order], truth[order], step[order], status[order]


def _runs(*keys: np.ndarray) -> np.ndarray:
    """Start indices of runs of equal consecutive key tuples (keys sorted), plus the end."""
    n = len(keys[0])
    change = np.zeros(n, bool)
    if n:
        change[0] = True
        for k in keys:
            change[1:] |= k[1:] != k[:-1]
    return np.append(np.flatnonzero(change), n)


def status_regressions(columns: Mapping) -> int:
    robot, truth, step, status = _groups(columns)
    if len(step) == 0:
        return 0
    cuts = _runs(robot, truth, step)
    held = np.maximum.reduceat(status, cuts[:-1])          # per (robot, truth, step)
    r, k = robot[cuts[:-1]], truth[cuts[:-1]]
    count = 0
    pairs = _runs(r, k)
    for a, b in zip(pairs[:-1], pairs[1:]):
        seq = held[a:b]
        if (seq < np.maximum.accumulate(seq)).any():
            count += 1
    return count


def _live(columns: Mapping, below: Status) -> np.ndarray:
    """Rows whose status is below `below` and whose robot does not know the entity gone."""
    live = np.asarray(columns["status"], dtype=np.int64) < int(below)
    if "gone" in columns:
        live &= ~np.asarray(columns["gone"], dtype=bool)
    return live


def max_duplicate_lifetime_steps(columns: Mapping) -> int:
    robot, truth, step, _ = _groups(columns, keep=_live(columns, Status.DELIVERED))
    if len(step) == 0:
        return 0
    cuts = _runs(robot, truth, step)
    dup = np.diff(cuts) >= 2                                 # per (robot, truth, step)
    r, k, s = robot[cuts[:-1]][dup], truth[cuts[:-1]][dup], step[cuts[:-1]][dup]
    if len(s) == 0:
        return 0
    # stretches: same (robot, truth) and consecutive steps
    start = np.ones(len(s), bool)
    start[1:] = (r[1:] != r[:-1]) | (k[1:] != k[:-1]) | (s[1:] != s[:-1] + 1)
    edges = np.append(np.flatnonzero(start), len(s))
    return int(np.diff(edges).max())


def object_error_mission_m(columns: Mapping) -> float:
    if "error" not in columns:
        return float("nan")
    err = np.asarray(columns["error"], dtype=np.float64)
    live = _live(columns, Status.CARRIED) & np.isfinite(err)
    live &= np.asarray(columns["truth"], dtype=np.int64) >= 0
    return float(np.median(err[live])) if live.any() else float("nan")


def trace_metrics(columns: Mapping) -> dict:
    return {"status_regressions": status_regressions(columns),
            "max_duplicate_lifetime_steps": max_duplicate_lifetime_steps(columns),
            "object_error_mission_m": object_error_mission_m(columns)}
