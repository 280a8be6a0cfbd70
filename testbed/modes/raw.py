"""Raw streaming (the paper's baseline): each robot sends its downsampled RGB-D frames first in
first out, and every receiver runs detection and mapping on what arrives."""
from testbed.modes.talking import RadioMode


class Raw(RadioMode):
    fifo = True
    colour_detector = True   # receivers detect targets in the frames they get

    def make_talker(self, i: int):
        from testbed.comms.talkers import RawTalker
        from testbed.perception.mapping import ColumnRays
        from testbed.scene.fusion import Fusion

        ep, cfg = self.ep, self.ep.cfg
        a, rb = ep.agents[i], ep.robots[i]
        talker = RawTalker(a, self.radio, cfg, ep.camera.K)
        rays = ColumnRays(talker.K, rb.cam_x, rb.cam_z, cfg.sensors.camera.max_range_m, col_stride=1,
                          self_radius=cfg.robot.radius, free_range=cfg.perception.detect_range_m)
        return talker, Fusion(a, talker, ep.detector, rays)

    def after_frames(self, frames, t: float) -> None:
        for i, f in frames:
            self.talkers[i].on_frame(f.seen.rgb, f.seen.depth)

    def post(self, i: int, t: float, step: int) -> None:
        self.talkers[i].step(t, step)
