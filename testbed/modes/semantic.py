"""Semantic communication (the paper's method): each robot sends object events, claims, sparse
anchors and bird's-eye edges of what it saw, and fixes its position against its teammates'
anchors in its shared scene."""
from __future__ import annotations

import numpy as np

from testbed.modes.talking import RadioMode


class Semantic(RadioMode):
    edges = True

    def start(self) -> None:
        from testbed.perception.anchors import SparseAnchors

        p = self.ep.cfg.perception
        self.anchors = SparseAnchors(p.anchor_voxel_m, p.anchor_budget, p.anchor_nb_neighbors, p.anchor_std_ratio,
                                     p.edge_z_min, p.edge_z_max, max_range=self.ep.cfg.sensors.camera.max_range_m)
        super().start()

    def make_talker(self, i: int):
        from testbed.comms.talkers import SemanticTalker
        from testbed.scene.fusion import Fusion
        from testbed.scene.shared_scene import SharedScene

        cfg, a = self.ep.cfg, self.ep.agents[i]
        talker = SemanticTalker(a, self.radio, cfg)
        a.know.scene = SharedScene(cfg.scene, cfg.world.size, estimated_poses=cfg.perception.mode == "realistic")
        return talker, Fusion(a, talker)

    def after_frames(self, frames, t: float) -> None:
        ep = self.ep
        if not frames:
            return
        with ep.prof.stage("edges"):
            probs = ep.edge_front_end.predict([f for _, f in frames])   # all robots at once
        for (i, frame), prob in zip(frames, probs):
            sem = ep.pipelines[i].describe(frame, prob, self.anchors)
            if ep.observer:
                ep.observer.on_edges(i, prob, sem.edge_mask, sem.edge_cells)
            self.share_semantics(i, sem)
            self.relocalize(i, t, sem.anchors)

    def share_semantics(self, i: int, sem) -> None:
        """Robot i's semantics of a frame go to its talker and into its own scene."""
        talker, scene, a = self.talkers[i], self.ep.agents[i].know.scene, self.ep.agents[i]
        talker.on_anchors(sem.anchors, sem.anchor_conf)
        scene.add_own_anchors(sem.anchors, sem.anchor_conf, a.cov)
        talker.on_edges(sem.edge_cells)
        scene.add_edges(sem.edge_cells)

    def relocalize(self, i: int, t: float, anchors: np.ndarray) -> None:
        """Robot i's position fix from its teammates' anchors (scene/relocalize.py), when due;
        anchors: what it placed from this frame."""
        ep = self.ep
        a = ep.agents[i]
        reloc = a.know.scene.relocalizer
        if reloc is None:
            return
        reloc.add_own(anchors, a.cov, fixed=bool(np.any(a.fix_shift)))
        if not reloc.due(t, a.cov):
            return
        with ep.prof.stage("fusion"):
            fix = reloc.fix(t, anchors, a.pose[:2], a.cov)
            if fix is None:
                return
            ep.fix_errors.append(float(np.hypot(*(fix.z - ep.robots[i].true_pose()[:2]))))   # scoring
            before, cov_before = np.array(a.pose[:2]), a.cov
            a.pose, a.cov = ep.pipelines[i].position_fix(fix)
            moved = np.array(a.pose[:2]) - before
            a.fix_shift = a.fix_shift + moved
            a.know.scene.position_fixed(moved, cov_before)
            a.events.append(f"fix:{fix.shift[0]:+.2f}:{fix.shift[1]:+.2f}")
