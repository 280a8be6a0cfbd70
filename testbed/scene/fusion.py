"""A receiver folds a teammate's message into its own knowledge: teammate table, object
table, occupancy grid. Semantic edges become obstacle cells, with the cells between the
sender and them marked free; anchors become obstacle cells; raw frames are mapped and
searched for targets exactly as the receiver's own frames are."""
from __future__ import annotations

import numpy as np

from testbed.agent import Teammate
from testbed.comms.messages import Heartbeat, RawPayload, SemanticUpdate, StatusChange
from testbed.perception.mapping import OBSTACLE_TOP_Z, FLOOR_Z, ColumnRays
from testbed.sensors.camera_model import Intrinsics
from testbed.types import Entity

EDGE_FREE_RANGE_M = 6.0


def edge_cells_world(edges) -> np.ndarray:
    r, c = np.nonzero(edges.mask)
    return np.stack([edges.origin_x + (c + 0.5) * edges.cell_m, edges.origin_y + (r + 0.5) * edges.cell_m], axis=1)


class Fusion:
    """One receiver's fusion of incoming messages."""

    def __init__(self, agent, talker, detector=None, raw_rays: ColumnRays | None = None):
        self.agent, self.talker = agent, talker
        self.detector = detector
        self.raw_rays = raw_rays

    def apply(self, sender: int, msg, t: float) -> None:
        a = self.agent
        h = msg.header
        mate = a.know.teammates.get(sender)
        if mate is None:
            mate = a.know.teammates[sender] = Teammate((h.x, h.y), h.stamp)
        if h.stamp >= mate.stamp:
            mate.xy, mate.stamp = (h.x, h.y), h.stamp
        mate.heard = t
        if isinstance(msg, Heartbeat):
            mate.busy, mate.goal = msg.busy, msg.goal
        elif isinstance(msg, StatusChange):
            self._status(msg)
        elif isinstance(msg, SemanticUpdate):
            self._semantic(msg)
        elif isinstance(msg, RawPayload):
            self._raw(msg, t)

    def _status(self, m: StatusChange) -> None:
        objs = self.agent.know.objects
        e = Entity(m.entity_id, m.label, m.x, m.y, m.z, 0.0, 0.3, m.status, m.robot_id, m.stamp)
        merged = objs.merge(e)
        self.talker.heard([merged])

    def _semantic(self, m: SemanticUpdate) -> None:
        a = self.agent
        merged = [a.know.objects.merge(e) for e in m.objects]
        if merged:
            self.talker.heard(merged)
        grid = a.know.grid
        if m.edges is not None and m.edges.mask.any():
            cells = edge_cells_world(m.edges)
            origin = np.array([m.header.x, m.header.y])
            near = np.hypot(*(cells - origin).T) < EDGE_FREE_RANGE_M
            if near.any():
                grid.integrate_rays(origin, cells[near], np.ones(int(near.sum()), bool))
            if (~near).any():
                grid.mark_occupied(cells[~near])
        if m.anchors is not None and len(m.anchors.points):
            p = m.anchors.points
            self.talker.heard_anchors(p)
            band = (p[:, 2] > FLOOR_Z) & (p[:, 2] < OBSTACLE_TOP_Z)
            if band.any():
                grid.mark_occupied(p[band, :2], weight=0.5)

    def _raw(self, m: RawPayload, t: float) -> None:
        if m.depth_mm is None:
            return
        depth = m.depth_mm.astype(np.float32) / 1000.0
        depth[m.depth_mm == 0] = np.nan
        pose = (m.header.x, m.header.y, m.header.theta)
        r = self.raw_rays.rays(depth, pose)
        self.agent.know.grid.integrate_rays(r.origin, r.ends, r.hit)
        if self.detector is not None and m.rgb is not None:
            K = Intrinsics(m.rgb.shape[1], m.rgb.shape[0], m.fx, m.fy, m.cx, m.cy)
            dets, _ = self.detector.detect(m.rgb, depth, K, pose, self.raw_rays.cam_x, self.raw_rays.cam_z)
            for d in dets:
                self.agent.know.objects.observe(d.label, d.xyz, d.sigma, m.header.stamp)
