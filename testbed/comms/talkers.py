"""What each robot puts on the radio.

SemanticTalker (the paper's method): object entities on E1 (new), E2 (moved), E3 (status);
claims and statuses at once; the structural layer on E4: the bird's-eye edge mask of the cells
the robot saw that no one sent, plus the anchors in voxels no one sent. "Sent" counts its own
updates, delivered or on the way, and what it heard from teammates. E4's d(E_t, E_sent) is the
fraction of the mask's cells that are set now and were never sent; it fires above comms.delta_e.

RawTalker (the baseline): the latest RGB-D frame every raw_period_steps, first in first out;
statuses and claims wait in the same queue. No events, no priority.

Both send a heartbeat every heartbeat_s (the semantic talker also when its intent changes): it
names the sender's current target, which makes claims soft state (see Fusion._claims_of), so a
lost claim or release cannot hold a target forever."""
from __future__ import annotations

import math

import cv2
import numpy as np

from testbed.comms.events import EventTrigger
from testbed.comms.messages import (Anchors, EdgeMask, Header, Heartbeat, RawPayload, SemanticUpdate,
                                    StatusChange)
from testbed.comms.codec import anchor_layout, on_anchor_grid
from testbed.comms.keygrid import KeyGrid
from testbed.comms.radio import Radio
from testbed.sensors.camera_model import Intrinsics
from testbed.types import Status

MAX_OBJECTS = 20   # the paper's K
SENT_MARGIN_M = 2.0   # sent cells and voxels: a grid over the world, the camera's range and this
                      # margin around it (depth noise and drift reach beyond the walls); a set beyond
GOAL_NEWS_M = 2.0  # a goal that moved this far is news


def header(agent, radio: Radio, t: float) -> Header:
    x, y, th = agent.pose
    fx, fy = agent.fix_shift
    return Header(agent.id, radio.next_seq(agent.id), t, x, y, th, agent.pose_cov(), fx, fy)


class HeartbeatClock:
    """A heartbeat at least every period_s: I am alive, here, after this target."""

    def __init__(self, period_s: float):
        self.period_s = period_s
        self.last_t = -math.inf

    def due(self, t: float) -> bool:
        return t - self.last_t >= self.period_s - 1e-9

    def send(self, agent, radio: Radio, t: float) -> None:
        target = agent.target if agent.target is not None else -1
        radio.post(agent.id, Heartbeat(header(agent, radio, t), agent.busy(), target, agent.goal,
                                       agent.state == "carry"), "HB")
        self.last_t = t


def status_message(agent, radio: Radio, eid: int, t: float) -> StatusChange:
    e = agent.know.objects.get(eid)
    # a claim, load or release travels with the time it was made, not the time it is sent: two
    # robots that claimed one box in the same step then both find the same claim earlier
    stamp = e.stamp if e.status >= Status.CLAIMED else t
    return StatusChange(header(agent, radio, t), e.id, e.status, e.claimer, stamp, e.x, e.y, e.z, e.label,
                        absent=e.id in agent.know.objects.gone)


class SemanticTalker:
    def __init__(self, agent, radio: Radio, cfg):
        self.agent, self.radio, self.cfg = agent, radio, cfg
        self.trigger = EventTrigger(cfg.comms)
        p = cfg.perception
        self.cell = p.edge_cell_m
        self.grid = p.edge_grid
        self.pending_cells: set[tuple[int, int]] = set()   # edge cells seen, not yet sent
        w, h, m, dz = *cfg.world.size, cfg.sensors.camera.max_range_m + SENT_MARGIN_M, SENT_MARGIN_M
        self.sent_cells = KeyGrid.covering((-m, -m), (w + m, h + m), self.cell)
        self.pending_anchors: dict[tuple[int, int, int], tuple] = {}
        self.sent_voxels = KeyGrid.covering((-m, -m, -dz), (w + m, h + m, cfg.world.wall_height + dz), p.anchor_voxel_m)
        self.in_flight: dict[int, tuple[set, dict]] = {}     # tag -> (cells, {voxel: (point, conf)})
        self._tag = 0
        self._seen_drops = 0
        self.last_post_t = -math.inf
        self.heartbeat = HeartbeatClock(cfg.comms.heartbeat_s)
        self.last_intent = None     # (busy, goal) last told to the team
        self.xy_bits, self.z_bits, self.conf_bits = anchor_layout(p.anchor_bits)

    # ------------------------------------------------------------------ inputs

    def on_edges(self, cells_xy: np.ndarray) -> None:
        new = self.sent_cells.missing(np.floor(cells_xy / self.cell).astype(np.int64))
        for cells, _ in self.in_flight.values():    # on the way already: not news
            new -= cells
        self.pending_cells |= new

    def on_anchors(self, points: np.ndarray, conf: np.ndarray) -> None:
        # keyed as receivers will key them: a point rounded over a voxel's face is in the next one
        points = on_anchor_grid(points, self.cfg.comms.anchor_step_m)
        vox = np.floor(points / self.cfg.perception.anchor_voxel_m).astype(np.int64)
        self._pend_anchors(zip(map(tuple, vox), points, conf), self.sent_voxels.contains(vox))

    def _pend_anchors(self, items, sent) -> None:
        """Anchors (voxel, point, confidence) become pending unless their voxel was sent or is
        on the way; the most confident anchor of a voxel stays."""
        flying = [voxels for _, voxels in self.in_flight.values()]
        for (k, p, c), was_sent in zip(items, sent):
            if was_sent or any(k in v for v in flying):
                continue
            if k not in self.pending_anchors or c > self.pending_anchors[k][1]:
                self.pending_anchors[k] = (p, float(c))

    def heard(self, entities) -> None:
        """Entities learned from teammates count as known to the team: no echo."""
        self.trigger.mark_sent(self.last_post_t if self.last_post_t > -math.inf else 0.0, entities)

    def heard_edges(self, cells_xy: np.ndarray) -> None:
        """Edge cells a teammate already sent are known to the team: not news to send."""
        keys = np.floor(cells_xy / self.cell).astype(np.int64)
        self.sent_cells.add(keys)
        self.pending_cells -= set(map(tuple, keys.tolist()))

    def heard_anchors(self, points: np.ndarray) -> None:
        """Voxels a teammate already sent are known to the team: not worth sending again."""
        vox = np.floor(points / self.cfg.perception.anchor_voxel_m).astype(np.int64)
        keys = set(map(tuple, vox))
        self.sent_voxels.add(vox)
        for k in keys:
            self.pending_anchors.pop(k, None)

    # ------------------------------------------------------------------ one step

    def step(self, t: float) -> None:
        a, radio = self.agent, self.radio
        posted = False
        for eid in a.take_status_news():
            radio.post(a.id, status_message(a, radio, eid, t), "status")
            e = a.know.objects.get(eid)
            self.trigger.mark_sent(t, [e])
            posted = True
        mine = [e for e in (a.know.objects.get(i) for i in a.take_touched()) if e is not None]
        fired = self.trigger.check(t, mine)
        ids = self.trigger.changed()
        if ids:
            objs = [e for e in mine if e.id in ids][:MAX_OBJECTS]
            events = sorted(fired & {"E1", "E2", "E3"})
            radio.post(a.id, SemanticUpdate(header(a, radio, t), objects=objs), events)
            self.trigger.mark_sent(t, objs)
            posted = True
        self._completed()
        if self.structure_change() > self.cfg.comms.delta_e:
            self._post_structure(t)
            posted = True
        if posted:
            self.last_post_t = t
        if self._intent_changed() or self.heartbeat.due(t):
            self.heartbeat.send(a, radio, t)
            self.last_intent = (a.busy(), a.goal)
            self.last_post_t = t

    def _intent_changed(self) -> bool:
        """A new exploration goal or load matters to teammates' choices: tell them."""
        a = self.agent
        if self.last_intent is None:
            return True
        busy, goal = self.last_intent
        if busy != a.busy() or (goal is None) != (a.goal is None):
            return True
        return goal is not None and math.dist(goal, a.goal) > GOAL_NEWS_M

    def structure_change(self) -> float:
        """d(E_t, E_sent): never-sent set cells as a fraction of the mask's cells."""
        return len(self.pending_cells) / float(self.grid * self.grid)

    def _post_structure(self, t: float) -> None:
        a = self.agent
        half = self.grid * self.cell / 2
        snap = self.cell * 8
        ox = math.floor((a.pose[0] - half) / snap) * snap
        oy = math.floor((a.pose[1] - half) / snap) * snap
        i0, j0 = int(round(ox / self.cell)), int(round(oy / self.cell))
        mask = np.zeros((self.grid, self.grid), bool)
        cells = {c for c in self.pending_cells if 0 <= c[0] - i0 < self.grid and 0 <= c[1] - j0 < self.grid}
        if cells:
            ij = np.array(sorted(cells)) - (i0, j0)
            mask[ij[:, 1], ij[:, 0]] = True      # rows are y, columns are x
        budget = self.cfg.perception.anchor_budget
        items = sorted(self.pending_anchors.items(), key=lambda kv: (-kv[1][1], kv[0]))[:budget]
        items.sort()     # by voxel: the codec's filtered anchors code neighbours' cells as deltas
        anchors = None
        if items:
            pts = np.array([v[0] for _, v in items])
            conf = np.array([v[1] for _, v in items])
            anchors = Anchors(pts, conf, self.cfg.comms.anchor_step_m, self.xy_bits, self.z_bits, self.conf_bits)
        # mask[r, c] is the cell centred at (ox + (c + 0.5) cell, oy + (r + 0.5) cell)
        msg = SemanticUpdate(header(a, self.radio, t), edges=EdgeMask(mask, self.cell, ox, oy, 0.0), anchors=anchors)
        self._tag += 1
        self.in_flight[self._tag] = (cells, dict(items))
        self.radio.post(a.id, msg, "E4", key="E4", tag=self._tag)
        # cells outside this mask's window stay pending for a later update around them
        self.pending_cells -= cells
        for k, _ in items:
            self.pending_anchors.pop(k, None)

    def _completed(self) -> None:
        """Structural updates that went out become sent; superseded ones return to pending."""
        done = {tag for r, tag in self.radio.completed_tags() if r == self.agent.id}
        for tag in list(self.in_flight):
            cells, voxels = self.in_flight[tag]
            if tag in done:
                self.sent_cells.add(cells)
                self.sent_voxels.add(list(voxels))
                del self.in_flight[tag]
        for r, posted, why in self.radio.scheduler.drops_since(self._seen_drops):
            if r == self.agent.id and posted.tag in self.in_flight:
                cells, voxels = self.in_flight.pop(posted.tag)
                self.pending_cells |= self.sent_cells.missing(cells)
                self._pend_anchors(((k, p, c) for k, (p, c) in voxels.items()),
                                   self.sent_voxels.contains(list(voxels)))
        self._seen_drops = self.radio.scheduler.drops


class RawTalker:
    def __init__(self, agent, radio: Radio, cfg, K: Intrinsics):
        self.agent, self.radio, self.cfg = agent, radio, cfg
        cc = cfg.comms
        self.size = (cc.raw_width, cc.raw_height)
        self.K = K.scaled(cc.raw_width, cc.raw_height)
        self.latest = None
        self.heartbeat = HeartbeatClock(cc.heartbeat_s)

    def on_frame(self, rgb: np.ndarray, depth: np.ndarray) -> None:
        self.latest = (rgb, depth)

    def heard(self, entities) -> None:
        pass

    def heard_anchors(self, points) -> None:
        pass

    def step(self, t: float, step: int) -> None:
        a, radio = self.agent, self.radio
        for eid in a.take_status_news():
            radio.post(a.id, status_message(a, radio, eid, t), "status")
        a.take_touched()
        if self.heartbeat.due(t):
            self.heartbeat.send(a, radio, t)
        if self.latest is None or step % self.cfg.comms.raw_period_steps:
            return
        rgb, depth = self.latest
        small_rgb = cv2.resize(rgb, self.size, interpolation=cv2.INTER_AREA)
        d = cv2.resize(np.nan_to_num(depth, nan=0.0), self.size, interpolation=cv2.INTER_NEAREST)
        depth_mm = np.clip(np.round(d * 1000.0), 0, 65535).astype(np.uint16)
        radio.post(a.id, RawPayload(header(a, radio, t), small_rgb, depth_mm, self.K.fx, self.K.fy,
                                    self.K.cx, self.K.cy), "raw")
