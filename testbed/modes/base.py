"""The run-mode interface: what a team's knowledge is, what a robot does for the team after a
camera frame and after a step, and what it does with what it hears. The episode calls these
hooks in this order: knowledge() once, start() once, then every camera round after_frames(),
every step after_step()."""
from __future__ import annotations

from testbed.agent import Knowledge
from testbed.coordination.grid import OccupancyGrid
from testbed.coordination.searched import SearchedLayer
from testbed.scene.objects import ObjectTable


class Mode:
    """No radio, no sharing: each robot works from what it sees itself. Subclasses override
    the hooks they need; `self.ep` is the episode (cfg, agents, robots, pipelines, prof)."""
    colour_detector = False   # True: the episode builds the colour detector even with ideal perception
    edges = False             # True: the episode builds the edge front end for after_frames

    def __init__(self, episode):
        self.ep = episode
        self.radio = None     # a comms.radio.Radio where the mode talks over the channel

    def knowledge(self, n_robots: int) -> list[Knowledge]:
        """The team's knowledge, one per robot (the same object several times to share it)."""
        return [self.own_knowledge(i) for i in range(n_robots)]

    def own_knowledge(self, owner: int, searched: bool = True) -> Knowledge:
        cfg = self.ep.cfg
        grid = OccupancyGrid(cfg.world.size, cfg.coordination.grid_cell_m)
        layer = None
        if searched and cfg.coordination.searched_range_m > 0:
            layer = SearchedLayer(grid, self.ep.camera.K.hfov, cfg.coordination.searched_range_m)
        return Knowledge(grid, ObjectTable(owner, cfg.scene.object_gate_m, cfg.scene.object_gate_sigmas,
                                           cfg.scene.object_gate_max_m), searched=layer)

    def start(self) -> None:
        """After the agents exist: build what the mode talks with (radio, talkers, scenes)."""

    def after_frames(self, frames, t: float) -> None:
        """frames: [(robot index, pipeline.Frame)] of this camera round, live robots only, each
        already mapped into its robot's knowledge."""

    def after_step(self, t: float, step: int) -> None:
        """End of a step: what robots send, and what the receivers do with what arrives."""
        for a in self.ep.agents:
            a.take_touched(), a.take_status_news()   # nobody to tell

    def comm_bits(self) -> int | None:
        """Bits that crossed the channel; None where nothing is encoded."""
        return 0

    def comm_metrics(self) -> dict:
        """comm_bits and, with a radio, its breakdown, rejections and packet-log metrics."""
        r = self.radio
        return {"comm_bits": self.comm_bits(),
                "comm_bits_by_kind": r.bits_by_section() if r else {},
                "packets_rejected": r.rejected() if r else {},
                **(r.log.metrics() if r else {})}
