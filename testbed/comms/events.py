"""Event triggers E1-E4 and the heartbeat for one robot: decide *whether* to transmit.

The "last sent" state moves only in mark_sent, which the caller invokes once a message was
really handed to the channel (scheduler.completed), so an update that is still queued, or was
superseded, keeps firing until it gets out.

- E1 new target: an entity id never sent.
- E2 moved: an entity already sent whose position moved more than delta_p_m (3D distance) or
  whose heading turned more than delta_theta_rad (wrapped) since it was last sent.
- E3 status change: status or claimer differs from what was last sent (a claim changing hands
  matters to allocation as much as a status does).
- E4 edge map change: d(E_t, E_last) > delta_e, see edge_change.
- HB: nothing else fired and nothing was sent for heartbeat_s seconds (or ever).
"""
from __future__ import annotations

import math
from typing import Iterable

import numpy as np

from testbed.comms.settings import CommsConfig
from testbed.geometry import wrap_angle
from testbed.types import Entity



def edge_change(prev: np.ndarray | None, cur: np.ndarray) -> float:
    """d(E_t, E_last): the Jaccard distance |cur XOR prev| / |cur OR prev| (cells that differ
    over the union of set cells), in [0, 1]. Two empty masks: 0 (nothing changed). Nothing sent
    yet, or a different shape (the grid itself changed): 1 if cur has any set cell."""
    cur = np.asarray(cur, dtype=bool)
    if prev is None or np.shape(prev) != cur.shape:
        return 1.0 if cur.any() else 0.0
    prev = np.asarray(prev, dtype=bool)
    union = np.count_nonzero(cur | prev)
    return 0.0 if union == 0 else np.count_nonzero(cur ^ prev) / union


class EventTrigger:
    """One robot's triggers. check() says what fired; fired_ids holds, for E1/E2/E3, the
    entity ids that caused it (so the caller can send just those)."""

    def __init__(self, cfg: CommsConfig):
        self.cfg = cfg
        self._sent: dict[int, tuple] = {}      # id -> (x, y, z, theta, status, claimer)
        self._sent_mask: np.ndarray | None = None
        self._last_sent_t: float | None = None
        self.fired_ids: dict[str, set[int]] = {"E1": set(), "E2": set(), "E3": set()}

    def check(self, t: float, entities: Iterable[Entity] = (), edge_mask: np.ndarray | None = None) -> set[str]:
        fired: set[str] = set()
        self.fired_ids = {"E1": set(), "E2": set(), "E3": set()}
        for e in entities:
            last = self._sent.get(e.id)
            if last is None:
                self.fired_ids["E1"].add(e.id)
                continue
            x, y, z, theta, status, claimer = last
            if math.dist((e.x, e.y, e.z), (x, y, z)) > self.cfg.delta_p_m or \
                    abs(wrap_angle(e.theta - theta)) > self.cfg.delta_theta_rad:
                self.fired_ids["E2"].add(e.id)
            if int(e.status) != status or e.claimer != claimer:
                self.fired_ids["E3"].add(e.id)
        fired.update(k for k, ids in self.fired_ids.items() if ids)
        if edge_mask is not None and edge_change(self._sent_mask, edge_mask) > self.cfg.delta_e:
            fired.add("E4")
        if not fired and (self._last_sent_t is None or t - self._last_sent_t >= self.cfg.heartbeat_s - 1e-9):
            fired.add("HB")
        return fired

    def changed(self) -> set[int]:
        """Entity ids that fired E1, E2 or E3 in the last check."""
        return set().union(*self.fired_ids.values())

    def mark_sent(self, t: float, entities: Iterable[Entity] = (), edge_mask: np.ndarray | None = None) -> None:
        """A message went out at time t carrying these entities and/or this edge mask (any
        message, a heartbeat included, resets the heartbeat clock)."""
        for e in entities:
            self._sent[e.id] = (e.x, e.y, e.z, e.theta, int(e.status), e.claimer)
        if edge_mask is not None:
            self._sent_mask = np.array(edge_mask, dtype=bool)
        self._last_sent_t = t if self._last_sent_t is None else max(self._last_sent_t, t)
