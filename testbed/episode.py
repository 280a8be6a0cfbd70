"""One episode: build the world, spawn the team, then step by step run physics ticks, camera
frames (pipeline.py), the run mode's communication (modes/) and the robots' decisions, and
score the outcome against ground truth (scoring/episode_metrics.py)."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from testbed import plugins
from testbed.agent import Agent
from testbed.config import Config
from testbed.faults import kill_due
from testbed.scoring.episode_metrics import Tally, episode_metrics, truth_of
from testbed.scoring.detection_score import DetectionScore
from testbed.perception.mapping import ColumnRays
from testbed.pipeline import FramePipeline
from testbed.profiling import Profiler
from testbed.robot.diffdrive import DiffDriveRobot
from testbed.scoring.entity_log import EntityLog
from testbed.scoring.quality import duplicate_pursuits, phantom_pursuit
from testbed.scene.snapshots import SnapshotTaker
from testbed.sensors.camera import RgbdCamera
from testbed.sensors.proximity import ProximityRing
from testbed.sim import layout as layout_mod
from testbed.sim.carry import Carry
from testbed.sim.seeds import Seeds
from testbed.sim.world import SimWorld
from testbed.trace import Trace


@dataclass
class EpisodeResult:
    metrics: dict
    trace: Trace
    layout: layout_mod.Layout
    true_paths: list[np.ndarray]
    est_paths: list[np.ndarray]
    extras: dict = field(default_factory=dict)


class Episode:
    def __init__(self, cfg: Config, progress=None, stream_dir=None, observer=None):
        """progress(step, delivered, targets) is called after every step. stream_dir: a folder
        to stream the trace, the entity log and the packet log to (trace.parquet,
        entities.parquet, packets.parquet) as the episode goes instead of holding them in
        memory; their write() there finishes them. observer: sees the episode as it goes and
        changes nothing (viz/record.py)."""
        self.cfg, self.progress, self.observer = cfg, progress, observer
        n = cfg.run.robots
        self.seeds = Seeds.split(cfg.run.seed, n)
        self.layout = layout_mod.generate(cfg.world, n, self.seeds.world)
        self.world = SimWorld(cfg.world, self.layout, cfg.rates.physics_hz,
                              solver_iterations=cfg.rates.physics_solver_iterations)
        self.robots = [DiffDriveRobot(cfg.robot, self.world.client, s) for s in self.layout.starts]
        self.camera = RgbdCamera(cfg.sensors.camera, self.world.client)
        self.carry = Carry(self.world, self.robots, cfg.world.targets.size)
        self.mode = plugins.MODES.get(cfg.run.mode)(self)
        self.agents = self._make_agents(self.mode.knowledge(n))
        self.target_ids, self.robot_ids = np.array(self.world.target_ids), np.array([rb.body for rb in self.robots])
        self.detector = self._make_detector()
        self.stream_dir = None if stream_dir is None else Path(stream_dir)
        self.mode.start()
        self.sensing = self._make_sensing()
        # the ring sees boxes on the floor too (carried and parked ones collide with nothing):
        # a robot passing one must not shove it away from where the team has it mapped
        self.proximity = ProximityRing(self.world.client, (), self.seeds.sensors, 0.01 * cfg.noise.scale,
                                       start_m=cfg.robot.radius)
        for a, rb in zip(self.agents, self.robots):
            a.pose = rb.true_pose()   # every robot knows where it starts
        out = self.stream_dir
        self.trace = Trace(out and out / "trace.parquet", per_step={"duplicate_pursuits": duplicate_pursuits})
        self.prof = Profiler(cfg.run.profile)
        self.pipelines = [FramePipeline(rb, self.camera, s, cfg, self.prof) for rb, s in zip(self.robots, self.sensing)]
        self.edge_front_end = self._make_edge_front_end()
        self.det_score = DetectionScore(self.world.target_ids, self.world.target_labels,   # scoring only
                                        min_range_m=cfg.sensors.camera.min_range_m + cfg.world.targets.size / 2)
        self.entity_log = EntityLog(self.world.target_labels, cfg.scene.object_gate_m,   # scoring only
                                    out and out / "entities.parquet")
        self.snapshots = SnapshotTaker(cfg.run.snapshot_every, cfg.run.snapshot_robot)
        self.fix_errors: list[float] = []   # scoring only: each position fix's z against the truth

    radio = property(lambda self: self.mode.radio)
    anchors = property(lambda self: getattr(self.mode, "anchors", None))   # semantic: the extractor
    talkers = property(lambda self: getattr(self.mode, "talkers", []))     # radio modes: one a robot

    # ------------------------------------------------------------------ setup

    def _make_agents(self, knowledge) -> list[Agent]:
        cfg, agents = self.cfg, []
        for i, (robot, know) in enumerate(zip(self.robots, knowledge)):
            rays = ColumnRays(self.camera.K, robot.cam_x, robot.cam_z, cfg.sensors.camera.max_range_m,
                              self_radius=cfg.robot.radius, free_range=cfg.perception.detect_range_m)
            agents.append(Agent(i, cfg, know, rays, self.layout.depot))
        return agents

    def _make_detector(self):
        """The colour detector realistic robots (and the modes that ask for it) use; never the mask."""
        from testbed.perception.detectors import colour_detector

        if self.cfg.perception.mode == "ideal" and not self.mode.colour_detector:
            return None
        return colour_detector(self.world, self.cfg)

    def _make_edge_front_end(self):
        """Built with the episode (PiDiNet's weights load once), for the modes that use edges."""
        from testbed.perception.edge_frontends import default_front_end

        if not self.mode.edges:
            return None
        name = self.cfg.perception.edge_front_end or default_front_end(self.cfg)
        return plugins.EDGES.get(name)(self.cfg, self.camera.K)

    def _make_sensing(self) -> list:
        from testbed.perception.detectors import default_detector
        from testbed.sensing import IdealSensing, RealisticSensing

        targets = plugins.DETECTORS.get(self.cfg.perception.detector or default_detector(self.cfg))(self)
        if self.cfg.perception.mode == "ideal":
            return [IdealSensing(rb, self, targets) for rb in self.robots]
        return [RealisticSensing(rb, self, i, rng, targets)
                for i, (rb, rng) in enumerate(zip(self.robots, self.seeds.robots))]

    # ------------------------------------------------------------------ loop

    def run(self) -> EpisodeResult:
        cfg, r = self.cfg, self.cfg.rates
        ticks = max(int(round(r.step_s * r.control_hz)), 1)
        dt = r.step_s / ticks
        cam_period = 1.0 / cfg.sensors.camera.rate_hz
        n_targets = len(self.world.target_ids)
        tally = Tally(np.array([rb.true_pose()[:2] for rb in self.robots]), n_targets)
        next_cam, t, step = 0.0, 0.0, 0
        wall0 = time.perf_counter()
        if self.observer:
            self.observer.on_world(self.layout, self.camera.K)
        for step in range(1, cfg.run.max_steps + 1):
            kill_due(self.cfg.faults, step, self.agents, self.robots, self.carry)
            for _ in range(ticks):
                self._physics_tick(t, dt)
                t += dt
                with self.prof.stage("ekf"):
                    for a, sense in zip(self.agents, self.sensing):
                        a.pose, a.cov = sense.control_tick(dt)
                tally.moved(np.array([rb.true_pose()[:2] for rb in self.robots]))
                if t + 1e-9 >= next_cam:
                    next_cam += cam_period
                    self._camera_round(t, step, tally)
                self._act(t, step, tally)
            self.mode.after_step(t, step)
            with self.prof.stage("planning"):
                for a in self.agents:
                    a.decide(t)
            if self.observer:   # the poses and events the trace is about to log
                self.observer.on_step(step, t, self.agents, self.robots, self.radio, self.world)
            self._record(step, t, tally)
            if self.progress:
                self.progress(step, self.carry.delivered_count, n_targets)
            if cfg.run.stop_when_done and self.carry.delivered_count == n_targets:
                break
        self.snapshots.maybe(step, self.agents, self.robots, last=True)
        metrics = episode_metrics(self, tally, step, t, time.perf_counter() - wall0)
        if self.prof.enabled:
            metrics["profile"] = self.prof.summary()
        self.world.close()
        return EpisodeResult(metrics, self.trace, self.layout,
                             [pth.array() for pth in tally.true_paths], [pth.array() for pth in tally.est_paths],
                             extras={"entities": self.entity_log, "snapshots": self.snapshots.items,
                                     "packets": self.radio.log if self.radio else None})

    def _physics_tick(self, t: float, dt: float) -> None:
        """Proximity ring, each robot's command, then the physics substeps of one control tick."""
        substeps = max(int(round(self.cfg.rates.physics_hz * dt)), 1)
        ranges = self.proximity.read([rb.true_pose() for rb in self.robots], self.robot_ids)
        for a, rb, rg in zip(self.agents, self.robots, ranges):
            a.proximity = rg
            rb.command(*a.control(t, dt))
        with self.prof.stage("physics"):
            for _ in range(substeps):
                for rb in self.robots:
                    rb.actuate(dt / substeps)
                self.world.step(1)

    def _camera_round(self, t: float, step: int, tally: Tally) -> None:
        """Every live robot's frame: observed, believed, scored, mapped; then the mode's turn."""
        frames = []
        for i, (a, rb, pipe) in enumerate(zip(self.agents, self.robots, self.pipelines)):
            if not a.alive:
                continue
            frame = pipe.observe(t, a)
            seen = frame.seen
            a.pose, a.cov = seen.pose, seen.cov
            if self.observer:
                self.observer.on_frame(i, step, t, frame.eye, frame.R, seen)
            tally.discovered(seen.detections, step, self.world.target_positions(), self.world.target_labels)
            self.det_score.add(frame.image.seg, frame.eye, self.world.target_positions(), self.carry.on_floor(),
                               seen.detections, a.pose, rb.true_pose())
            with self.prof.stage("mapping"):
                a.on_frame(seen.depth, seen.detections, t, targets=seen.targets, teammates=seen.teammates)
            frames.append((i, frame))
        self.mode.after_frames(frames, t)

    def _act(self, t: float, step: int, tally: Tally) -> None:
        """Pickups and deliveries the robots asked for, done (or not) by the physics."""
        for i, a in enumerate(self.agents):
            if a.want_pickup:
                e = a.know.objects.get(a.target)
                k = self.carry.try_pickup(i, e.label, self.cfg.robot.reach_m)
                a.picked_up(t) if k is not None else a.pickup_failed()
            if a.want_deliver:
                k = self.carry.deliver(i)
                if k is not None:
                    tally.delivered_step[k] = step
                    a.delivered(t)
                else:
                    a.want_deliver = False

    def _record(self, step: int, t: float, tally: Tally) -> None:
        """Scoring: the step's trace rows, paths, every robot's object table and snapshots."""
        on_floor = self.carry.on_floor()
        for i, (a, rb) in enumerate(zip(self.agents, self.robots)):
            tx, ty, tth = rb.true_pose()
            tally.true_paths[i].append(tx, ty)
            tally.spells.update(i, step, (tx, ty), a.alive and a.state != "idle")
            truth = truth_of(a, self.layout)
            tally.phantom_pursuits += phantom_pursuit(a.state, truth, on_floor)
            tally.est_paths[i].append(*a.pose[:2])
            sd = np.sqrt(np.clip(np.diag(a.cov), 0.0, None))   # the filter's own belief
            self.trace.add(step=step, t=t, robot=i, x_true=tx, y_true=ty, yaw_true=tth,
                           x_est=a.pose[0], y_est=a.pose[1], yaw_est=a.pose[2],
                           sd_x_est=float(sd[0]), sd_y_est=float(sd[1]), sd_yaw_est=float(sd[2]), state=a.state,
                           target=-1 if a.target is None else a.target, target_truth=truth,
                           carrying=self.carry.carried_by(i) is not None, events=";".join(a.events),
                           discovered=tally.found(), delivered=self.carry.delivered_count)
            a.events = []
        self.trace.end_step()
        with self.prof.stage("scene_log"):
            self.entity_log.record(step, self.agents, self.world.target_positions(), self.carry.on_floor())
            self.snapshots.maybe(step, self.agents, self.robots)
