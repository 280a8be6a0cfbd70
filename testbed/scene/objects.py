"""A robot's table of object entities: its own detections and what teammates reported.
Association by label within a gate, confidence-weighted fusion, statuses merged monotonically
(delivered > carried > claimed > unassigned), concurrent claims broken deterministically."""
from __future__ import annotations

import copy

import numpy as np

from testbed.types import Entity, Status

MIN_SIGMA = 0.02


def _claim_wins(new: Entity, old: Entity) -> bool:
    """Between two claims on one entity: the earlier stamp wins, then the lower robot id."""
    return (new.stamp, new.claimer) < (old.stamp, old.claimer)


def worst_std(cov2) -> float:
    """Std along the worst direction of a 2x2 position covariance."""
    return float(np.sqrt(max(np.linalg.eigvalsh(np.asarray(cov2, float))[-1], 0.0)))


def discoverer(eid: int) -> int:
    """The robot whose frame an entity was first placed in (ids are robot << 16 | track)."""
    return eid >> 16


class ObjectTable:
    """gate_m: same label within this is one object. Between entities first seen by different
    robots (so placed from different estimated frames), the gate widens to gate_sigmas times
    their combined position sigma, up to gate_max_m: two drifted reports of one box can lie
    further apart than gate_m. A teammate's report carries the spread between its frame and
    mine in its sigma (Fusion.frame_spread) as it was when the report arrived; my own sightings
    carry the detector's only. Frames keep drifting apart after that, so where frame_cov holds
    both discoverers' latest position covariances, the gate is sized from the larger of that
    sigma and their frames' spread now (coalesce_all then looks again at every pair)."""

    def __init__(self, owner: int, gate_m: float, gate_sigmas: float = 0.0, gate_max_m: float | None = None):
        self.owner = owner
        self.gate = gate_m
        self.gate_sigmas = gate_sigmas
        self.gate_max = gate_m if gate_max_m is None else max(gate_m, gate_max_m)
        self.entities: dict[int, Entity] = {}
        self._next = 0
        self.gone: set[int] = set()      # entities this robot saw to be absent
        self.alias: dict[int, int] = {}  # merged duplicate id -> the id kept
        self.frame_cov: dict[int, np.ndarray] = {}   # robot -> its frame's latest 2x2 position covariance

    def get(self, eid: int) -> Entity | None:
        while eid in self.alias:
            eid = self.alias[eid]
        return self.entities.get(eid)

    def _nearest(self, label: str, xyz, exclude=(), gate: float | None = None,
                 like: Entity | None = None) -> Entity | None:
        """The nearest entity of `label` within the gate of xyz. like: the entity xyz stands
        for, when it is one; across frames the gate then widens by both sigmas."""
        best, best_score = None, np.inf
        base = self.gate if gate is None else gate
        # carried entities keep the place they were picked up from, where no other target of
        # their label lies (targets are placed more than a gate apart): a box seen there is the
        # same one, dropped or never picked up; delivered ones are in the depot
        for e in self.entities.values():
            if e.label != label or e.id in exclude or e.status >= Status.DELIVERED:
                continue
            d = float(np.hypot(e.x - xyz[0], e.y - xyz[1]))
            g = self._gate(e, like, base)
            if d <= g and d / g < best_score:
                best, best_score = e, d / g
        return best

    def _gate(self, e: Entity, like: Entity | None, base: float) -> float:
        if like is None or self.gate_sigmas <= 0 or discoverer(e.id) == discoverer(like.id):
            return base
        sigma = max(float(np.hypot(e.sigma, like.sigma)), self.spread_now(discoverer(e.id), discoverer(like.id)))
        return max(base, min(self.gate_sigmas * sigma, self.gate_max))

    def spread_now(self, i: int, j: int) -> float:
        """Std [m] of the offset between robot i's and robot j's frames along its worst
        direction, from their latest position covariances (0 where one is not known)."""
        if i not in self.frame_cov or j not in self.frame_cov:
            return 0.0
        return worst_std(self.frame_cov[i] + self.frame_cov[j])

    def regate(self, frame_covs: dict[int, np.ndarray]) -> None:
        """New latest position covariances of robots' frames (2x2), then coalesce_all."""
        self.frame_cov.update(frame_covs)
        self.coalesce_all()

    def coalesce_all(self) -> None:
        """The twin test of every open entity against the others under today's gates: two
        copies of one box from frames that have drifted apart since they arrived would
        otherwise wait for news of one of them."""
        for eid in list(self.entities):
            e = self.entities.get(eid)
            if e is not None and eid not in self.gone:
                self._coalesce(e)

    def observe(self, label: str, xyz, sigma: float, t: float) -> tuple[Entity, bool]:
        """Fuse one own detection; returns (entity, is_new)."""
        e = self._nearest(label, xyz)
        if e is None:
            eid = (self.owner << 16) | self._next
            self._next += 1
            e = Entity(eid, label, float(xyz[0]), float(xyz[1]), float(xyz[2]), 0.0,
                       max(sigma, MIN_SIGMA), Status.UNASSIGNED, -1, t)
            self.entities[eid] = e
            self.gone.discard(eid)
            return e, True
        self._fuse_position(e, xyz, sigma)
        if e.status < Status.CLAIMED:
            # a claimed or carried entity's stamp is the time of its claim or release, which
            # breaks ties between claims the same way at every robot: a sighting must not move it
            e.stamp = max(e.stamp, t)
        self.gone.discard(e.id)
        return self._coalesce(e), False

    @staticmethod
    def _fuse_position(e: Entity, xyz, sigma: float) -> None:
        w_old, w_new = 1.0 / e.sigma ** 2, 1.0 / max(sigma, MIN_SIGMA) ** 2
        k = w_new / (w_old + w_new)
        e.x += k * (xyz[0] - e.x)
        e.y += k * (xyz[1] - e.y)
        e.z += k * (xyz[2] - e.z)
        # keep some uncertainty: targets do not move, but the frame drifts
        e.sigma = max(float(np.sqrt(1.0 / (w_old + w_new))), MIN_SIGMA)

    def merge(self, other: Entity) -> Entity:
        """Fuse an entity received from a teammate. The same target known under two ids
        (found by label and gate) is kept under the lower id; the other becomes an alias."""
        mine = self.get(other.id)
        if mine is None:
            twin = self._nearest(other.label, (other.x, other.y, other.z), like=other)
            if twin is None:
                mine = copy.copy(other)
                self.entities[other.id] = mine
                return mine
            mine = twin
            if other.id < twin.id:
                self._retire(twin.id, other.id)
                mine.id = other.id
                self.entities[other.id] = mine
            else:
                self.alias[other.id] = twin.id
        if other.status >= Status.CARRIED or mine.status < Status.CARRIED:
            self._fuse_position(mine, (other.x, other.y, other.z), other.sigma)
        self.set_status(mine, other.status, other.claimer, other.stamp)
        return self._coalesce(mine)

    def _coalesce(self, e: Entity) -> Entity:
        """Two entities of one label that fusion has moved within the gate of each other are
        one target known twice: the twin test of `merge` runs only when an id is first heard,
        and two reports of one box from drifted frames can arrive further apart than the gate
        and converge later. The lower id stays and takes the other's position by confidence,
        its status by the monotone merge (claims broken as usual). Loads are left alone: a
        carried entity keeps its pickup place, and folding another box into it would lose
        that box if the two were different targets."""
        if e.status >= Status.CARRIED:
            return e
        twin = self._nearest(e.label, (e.x, e.y, e.z), exclude={e.id}, like=e)
        if twin is None or twin.status >= Status.CARRIED:
            return e
        keep, drop = (e, twin) if e.id < twin.id else (twin, e)
        self._fuse_position(keep, (drop.x, drop.y, drop.z), drop.sigma)
        self.set_status(keep, drop.status, drop.claimer, drop.stamp)
        both_gone = keep.id in self.gone and drop.id in self.gone
        self._retire(drop.id, keep.id)
        if not both_gone:      # one of them was just seen, or is still worth a look
            self.gone.discard(keep.id)
        return keep

    def mark_absent(self, other: Entity) -> Entity:
        """A teammate looked where its entity `other` should be and did not find it. Only that
        entity is marked gone: no twin test and no coalescing, which could fold the news into
        a box that is really there (the absent one is often a drifted copy of it)."""
        mine = self.get(other.id)
        if mine is None:
            mine = self.entities[other.id] = copy.copy(other)
        else:
            self.set_status(mine, other.status, other.claimer, other.stamp)
        self.gone.add(mine.id)
        return mine

    def set_status(self, e: Entity, status: Status, claimer: int, stamp: float) -> bool:
        """Monotone status merge; returns True if anything changed."""
        if status > e.status:
            e.status, e.claimer, e.stamp = Status(status), claimer, stamp
            return True
        if status == e.status and status in (Status.CLAIMED, Status.CARRIED) and claimer != e.claimer:
            if stamp < e.stamp and e.claimer < 0:
                return False    # a claim older than its release: stale news
            if claimer < 0:     # a release (lapsed claim, dropped load), newer than the claim
                if stamp > e.stamp:
                    e.claimer, e.stamp = -1, stamp
                    return True
                return False
            cand = Entity(e.id, e.label, e.x, e.y, e.z, e.theta, e.sigma, status, claimer, stamp)
            if e.claimer < 0 or _claim_wins(cand, e):
                e.claimer, e.stamp = claimer, stamp
                return True
        return False

    def absorb_twin(self, e: Entity, slack_m: float = 0.0) -> Entity:
        """A lost load just placed where its holder was last heard of: if that box has been
        seen again on the floor there (the same label within the gate plus slack_m: the load
        fell beside its holder, which may have moved on since it was last heard), the two are
        one target. The lower id stays; the twin brings what was seen (position) and who goes
        for it now; the status is the higher of the two, so it never goes back."""
        twin = self._nearest(e.label, (e.x, e.y, e.z), exclude={e.id}, gate=self.gate + slack_m)
        if twin is None:
            return e
        keep, drop = (e, twin) if e.id < twin.id else (twin, e)
        keep.x, keep.y, keep.z, keep.sigma = twin.x, twin.y, twin.z, twin.sigma
        keep.status, keep.claimer = max(e.status, twin.status), twin.claimer
        keep.stamp = max(e.stamp, twin.stamp)
        self._retire(drop.id, keep.id)
        return keep

    def _retire(self, old: int, kept: int) -> None:
        """The entity under id `old` is one with the entity kept under `kept`: it leaves the
        table, and `old` names `kept` from now on (what was known absent stays so)."""
        del self.entities[old]
        self.alias[old] = kept
        if old in self.gone:
            self.gone.discard(old)
            self.gone.add(kept)

    def release(self, e: Entity, stamp: float) -> None:
        """A lapsed claim (or a load dropped by a dead robot): the status stays, so statuses
        never go backwards, but the claimer becomes -1 and the target returns to the pool."""
        if e.status in (Status.CLAIMED, Status.CARRIED):
            e.claimer, e.stamp = -1, stamp

    def open_targets(self) -> dict[int, Entity]:
        return {i: e for i, e in self.entities.items() if i not in self.gone and (
            e.status == Status.UNASSIGNED or (e.status < Status.DELIVERED and e.claimer < 0))}
