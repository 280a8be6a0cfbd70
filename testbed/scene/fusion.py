"""A receiver folds a teammate's message into its own knowledge: teammate table, object
table, occupancy grid. Semantic edges become obstacle cells, with the cells between the
sender and them marked free; anchors become obstacle cells; raw frames are mapped and
searched for targets exactly as the receiver's own frames are."""
from __future__ import annotations

import numpy as np

from testbed.comms.messages import Heartbeat, RawPayload, SemanticUpdate, StatusChange
from testbed.perception.mapping import OBSTACLE_TOP_Z, FLOOR_Z, ColumnRays
from testbed.scene.carriers import carried_load
from testbed.scene.objects import worst_std
from testbed.scene.places import not_a_target_place
from testbed.scene.teammates import Teammate
from testbed.sensors.camera_model import Intrinsics
from testbed.types import Entity, Status

EDGE_FREE_RANGE_M = 6.0


def frame_offset_cov(sender_cov, my_cov) -> np.ndarray:
    """3x3 covariance of the offset (x, y, yaw) between a sender's estimated frame and mine:
    both start as the true frame, so it is both pose errors together."""
    return np.asarray(sender_cov, float)[:3, :3] + np.asarray(my_cov, float)[:3, :3]


def frame_spread(sender_cov, my_cov) -> float:
    """Std [m] of that offset's position along its worst direction."""
    return worst_std(frame_offset_cov(sender_cov, my_cov)[:2, :2])


def edge_cells_world(edges) -> np.ndarray:
    r, c = np.nonzero(edges.mask)
    return np.stack([edges.origin_x + (c + 0.5) * edges.cell_m, edges.origin_y + (r + 0.5) * edges.cell_m], axis=1)


class Fusion:
    """One receiver's fusion of incoming messages."""

    def __init__(self, agent, talker, detector=None, raw_rays: ColumnRays | None = None):
        self.agent, self.talker = agent, talker
        self.detector = detector
        self.raw_rays = raw_rays

    def _xy(self, sender: int, xy) -> np.ndarray:
        """A point from the sender's estimated frame in mine (identity without a scene)."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        scene = self.agent.know.scene
        return scene.aligner.apply_xy(sender, xy) if scene is not None else xy

    def apply(self, sender: int, msg, t: float) -> None:
        a = self.agent
        h = msg.header
        if a.know.scene is not None:   # its fixes since its last message move what it placed before
            a.know.scene.teammate_header(sender, h.stamp, (h.fix_x, h.fix_y), h.cov)
        if isinstance(msg, SemanticUpdate) and msg.anchors is not None and a.know.scene is not None \
                and len(msg.anchors.points):
            # register first, so everything else in this message uses the new correction
            a.know.scene.receive_anchors(sender, msg.anchors.points, msg.anchors.conf, t,
                                         frame_offset_cov(h.cov, a.cov), h.cov)
            if a.know.scene.relocalizer is not None:
                a.know.scene.relocalizer.add_reference(msg.anchors.points, h.cov, msg.anchors.conf,
                                                        fixed=bool(h.fix_x or h.fix_y))
        hx, hy = self._xy(sender, (h.x, h.y))[0]
        mate = a.know.teammates.get(sender)
        if mate is None:
            mate = a.know.teammates[sender] = Teammate((hx, hy), h.stamp)
        if h.stamp >= mate.stamp:
            mate.xy, mate.stamp = (hx, hy), h.stamp
            mate.cov = np.asarray(h.cov, float)[:2, :2].copy()
        mate.heard = t
        if isinstance(msg, Heartbeat):
            mate.busy, mate.target, mate.carrying = msg.busy, msg.target, msg.carrying
            mate.goal = tuple(self._xy(sender, msg.goal)[0]) if msg.goal is not None else None
            self._claims_of(sender, msg.target, h.stamp)
        elif isinstance(msg, StatusChange):
            self._status(msg)
        elif isinstance(msg, SemanticUpdate):
            self._semantic(msg)
        elif isinstance(msg, RawPayload):
            self._raw(msg, t)
        if a.know.searched is not None:   # after this message's edges reached my grid
            heading = a.know.scene.aligner.apply_yaw(sender, h.theta) if a.know.scene is not None else h.theta
            a.know.searched.mark_view(a.know.grid, hx, hy, heading)

    def _claims_of(self, sender: int, target: int, stamp: float) -> None:
        """Claims are soft state: each heartbeat names what its sender is after now. A claim
        in its name on anything else, older than the heartbeat, is released (the release was
        lost, or never sent); an open target it names becomes its claim (the claim was lost).
        Both messages are one-shot, and a lost one would otherwise hold a target forever: the
        claim only lapses when its holder goes silent. A target id I do not know changes
        nothing (it may be a merge I have not heard of). A load it no longer names stays
        carried: a living robot lets go of a load only in the depot, so it was delivered."""
        objs = self.agent.know.objects
        named = objs.get(target) if target >= 0 else None
        if target >= 0 and named is None:
            return
        for e in list(objs.entities.values()):
            if e.claimer == sender and e is not named and e.status == Status.CLAIMED and e.stamp < stamp:
                objs.release(e, stamp)
        if named is not None and named.claimer < 0 and named.status < Status.DELIVERED \
                and named.id not in objs.gone:
            objs.set_status(named, max(Status.CLAIMED, named.status), sender, stamp)

    def _status(self, m: StatusChange) -> None:
        objs = self.agent.know.objects
        x, y = self._xy(m.header.robot_id, (m.x, m.y))[0]
        e = Entity(m.entity_id, m.label, x, y, m.z, 0.0, 0.3, m.status, m.robot_id, m.stamp)
        # absent: the teammate looked and it is not there, so do not go and look again
        merged = objs.mark_absent(e) if m.absent else objs.merge(e)
        self.talker.heard([merged])

    def _semantic(self, m: SemanticUpdate) -> None:
        a = self.agent
        sender = m.header.robot_id
        scene = a.know.scene
        spread = frame_spread(m.header.cov, a.cov)
        merged = [a.know.objects.merge(self._entity_in_my_frame(sender, e, spread)) for e in m.objects]
        if merged:
            self.talker.heard(merged)
        grid = a.know.grid
        if m.edges is not None and m.edges.mask.any():
            cells = self._xy(sender, edge_cells_world(m.edges))
            origin = self._xy(sender, (m.header.x, m.header.y))[0]
            if scene is not None:
                scene.add_edges(cells)
            self.talker.heard_edges(cells)
            near = np.hypot(*(cells - origin).T) < EDGE_FREE_RANGE_M
            if near.any():
                grid.integrate_rays(origin, cells[near], np.ones(int(near.sum()), bool))
            if (~near).any():
                grid.mark_occupied(cells[~near])
        if m.anchors is not None and len(m.anchors.points):
            p = m.anchors.points
            if scene is not None:
                p = scene.aligner.apply_xyz(sender, p)
            self.talker.heard_anchors(p)
            band = (p[:, 2] > FLOOR_Z) & (p[:, 2] < OBSTACLE_TOP_Z)
            if band.any():
                grid.mark_occupied(p[band, :2], weight=0.5)

    def _entity_in_my_frame(self, sender: int, e: Entity, spread: float = 0.0) -> Entity:
        """A teammate's entity placed in my frame; its sigma grows by how far apart our
        frames may be (spread), so that my own sightings outweigh it in my map and the
        object gate between frames widens by it."""
        scene = self.agent.know.scene
        x, y = (e.x, e.y) if scene is None else scene.aligner.apply_xy(sender, np.array([[e.x, e.y]]))[0]
        theta = e.theta if scene is None else float(scene.aligner.apply_yaw(sender, e.theta))
        return Entity(e.id, e.label, float(x), float(y), e.z, theta,
                      float(np.hypot(e.sigma, spread)), e.status, e.claimer, e.stamp)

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
            a, speed = self.agent, self.agent.cfg.robot.max_speed
            for d in dets:
                if not_a_target_place(a, d.xyz) is None \
                        and carried_load(a.know, a.id, d.label, d.xyz, m.header.stamp, speed) is None:
                    self.agent.know.objects.observe(d.label, d.xyz, d.sigma, m.header.stamp)
