"""One episode: build the world, spawn the team, run physics, sensing, communication and
decisions step by step, and score the outcome against ground truth."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet as p

from testbed.agent import Agent, Knowledge, Teammate
from testbed.config import Config
from testbed.coordination.grid import OccupancyGrid
from testbed.history import Rows
from testbed.perception.detection import Detection
from testbed.scoring.detection_score import DetectionScore
from testbed.perception.mapping import ColumnRays
from testbed.profiling import Profiler
from testbed.coordination.searched import SearchedLayer
from testbed.sensors.proximity import ProximityRing
from testbed.robot.diffdrive import DiffDriveRobot
from testbed.scoring.entity_log import EntityLog
from testbed.scene.objects import ObjectTable
from testbed.scene.snapshots import SnapshotTaker
from testbed.sensors.camera import RgbdCamera
from testbed.sim import layout as layout_mod
from testbed.sim.world import SimWorld
from testbed.trace import Trace
from testbed.types import Status

CARRIED_MASS_KG = 0.02
DISCOVERY_GATE_M = 1.5   # scoring: a realistic detection this close to a true target found it


@dataclass
class Seeds:
    world: np.random.Generator
    sensors: np.random.Generator
    channel: np.random.Generator
    robots: list[np.random.Generator]

    @classmethod
    def split(cls, seed: int, n: int) -> "Seeds":
        ss = np.random.SeedSequence(seed)
        w, s, c, r = ss.spawn(4)
        return cls(np.random.default_rng(w), np.random.default_rng(s), np.random.default_rng(c),
                   [np.random.default_rng(x) for x in r.spawn(n)])


@dataclass
class EpisodeResult:
    metrics: dict
    trace: Trace
    layout: layout_mod.Layout
    true_paths: list[np.ndarray]
    est_paths: list[np.ndarray]
    extras: dict = field(default_factory=dict)


def _median(values) -> float | None:
    vals = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.median(vals)) if vals else None


class Carry:
    """Physical pickup (a fixed constraint to the payload point) and delivery."""

    def __init__(self, world: SimWorld, robots: list[DiffDriveRobot], size: float):
        self.world, self.robots, self.size = world, robots, size
        n = len(world.target_ids)
        self.state = ["floor"] * n            # floor | carried | delivered
        self.by = [-1] * n
        self.constraint = [None] * n
        self.delivered_count = 0

    def on_floor(self) -> np.ndarray:
        return np.array([s == "floor" for s in self.state], bool)

    def try_pickup(self, r: int, label: str, reach: float) -> int | None:
        """The nearest floor target of this label within reach of robot r, attached."""
        rx, ry, _ = self.robots[r].true_pose()
        best, best_d = None, reach
        for k, tid in enumerate(self.world.target_ids):
            if self.state[k] != "floor" or self.world.target_labels[k] != label:
                continue
            tx, ty, _ = self.world.target_position(k)
            d = math.hypot(tx - rx, ty - ry)
            if d <= best_d:
                best, best_d = k, d
        if best is None:
            return None
        c = self.world.client
        robot = self.robots[r]
        tid = self.world.target_ids[best]
        # a payload on top collides with nothing and weighs little: its contacts and its load
        # on the rear caster would make the wheels slip (and the odometry with them)
        p.setCollisionFilterGroupMask(tid, -1, 0, 0, physicsClientId=c)
        p.changeDynamics(tid, -1, mass=CARRIED_MASS_KG, localInertiaDiagonal=[CARRIED_MASS_KG * self.size ** 2 / 6] * 3,
                         physicsClientId=c)
        local = [-0.05, 0.0, robot.spec.payload_z * robot.spec.scale + self.size / 2]
        pos, orn = p.getBasePositionAndOrientation(robot.body, physicsClientId=c)
        R = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        p.resetBasePositionAndOrientation(tid, (np.asarray(pos) + R @ local).tolist(), orn, physicsClientId=c)
        self.constraint[best] = p.createConstraint(robot.body, -1, tid, -1, p.JOINT_FIXED, [0, 0, 0],
                                                   parentFramePosition=local, childFramePosition=[0, 0, 0],
                                                   physicsClientId=c)
        p.changeConstraint(self.constraint[best], maxForce=500, physicsClientId=c)
        self.state[best], self.by[best] = "carried", r
        return best

    def carried_by(self, r: int) -> int | None:
        for k, s in enumerate(self.state):
            if s == "carried" and self.by[k] == r:
                return k
        return None

    def deliver(self, r: int) -> int | None:
        k = self.carried_by(r)
        rx, ry, _ = self.robots[r].true_pose()
        if k is None or not self.world.in_depot(rx, ry, margin=0.3):
            return None
        c = self.world.client
        p.removeConstraint(self.constraint[k], physicsClientId=c)
        x0, y0, x1, _ = self.world.layout.depot
        per_row = max(int((x1 - x0 - 0.2) / (self.size + 0.1)), 1)
        i, j = self.delivered_count % per_row, self.delivered_count // per_row
        slot = [x0 + 0.15 + self.size / 2 + i * (self.size + 0.1), y0 + 0.15 + self.size / 2 + j * (self.size + 0.1), self.size / 2]
        tid = self.world.target_ids[k]
        p.resetBasePositionAndOrientation(tid, slot, [0, 0, 0, 1], physicsClientId=c)
        p.resetBaseVelocity(tid, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        # park it: static from now on, and out of the way. The filter must come after the
        # mass change: making a body static re-enters it in the broadphase with the default
        # filter, and parked boxes became invisible walls (the ring's rays skip them) in the depot
        p.changeDynamics(tid, -1, mass=0, physicsClientId=c)
        p.setCollisionFilterGroupMask(tid, -1, 0, 0, physicsClientId=c)
        self.state[k] = "delivered"
        self.delivered_count += 1
        return k

    def drop(self, r: int) -> int | None:
        """A dead robot lets go of its load: it falls beside it, back on the floor."""
        k = self.carried_by(r)
        if k is None:
            return None
        c = self.world.client
        p.removeConstraint(self.constraint[k], physicsClientId=c)
        x, y, th = self.robots[r].true_pose()
        p.resetBasePositionAndOrientation(self.world.target_ids[k],
                                          [x - 0.6 * math.cos(th), y - 0.6 * math.sin(th), self.size / 2],
                                          [0, 0, 0, 1], physicsClientId=c)
        p.setCollisionFilterGroupMask(self.world.target_ids[k], -1, 1, 1, physicsClientId=c)
        p.changeDynamics(self.world.target_ids[k], -1, mass=1.0, physicsClientId=c)
        self.state[k], self.by[k] = "floor", -1
        return k


class Episode:
    def __init__(self, cfg: Config, progress=None, stream_dir=None, observer=None):
        """progress(step, delivered, targets) is called after every step. stream_dir: a folder
        to stream the trace, the entity log and the packet log to (trace.parquet,
        entities.parquet, packets.parquet) as the episode goes instead of holding them in
        memory; their write() there finishes them. observer: sees the episode as it goes and
        changes nothing (testbed/viz/record.py's Recorder and its calls)."""
        self.cfg = cfg
        self.progress = progress
        self.observer = observer
        n = cfg.run.robots
        self.seeds = Seeds.split(cfg.run.seed, n)
        self.layout = layout_mod.generate(cfg.world, n, self.seeds.world)
        self.world = SimWorld(cfg.world, self.layout, cfg.rates.physics_hz,
                           solver_iterations=cfg.rates.physics_solver_iterations)
        self.robots = [DiffDriveRobot(cfg.robot, self.world.client, s) for s in self.layout.starts]
        self.camera = RgbdCamera(cfg.sensors.camera, self.world.client)
        self.carry = Carry(self.world, self.robots, cfg.world.targets.size)
        self.agents = self._make_agents()
        self.target_ids = np.array(self.world.target_ids)
        self.robot_ids = np.array([rb.body for rb in self.robots])
        self.detector = self._make_detector()
        self.stream_dir = None if stream_dir is None else Path(stream_dir)
        self._make_radio()
        self.sensing = self._make_sensing()
        # the ring sees boxes on the floor too (carried and parked ones collide with nothing):
        # a robot passing one must not shove it away from where the team has it mapped
        self.proximity = ProximityRing(self.world.client, (), self.seeds.sensors,
                                       0.01 * cfg.noise.scale, start_m=cfg.robot.radius)
        for a, rb in zip(self.agents, self.robots):
            a.pose = rb.true_pose()   # every robot knows where it starts
        from testbed.scoring.quality import duplicate_pursuits

        trace_file = entities_file = None
        if stream_dir is not None:
            trace_file, entities_file = Path(stream_dir) / "trace.parquet", Path(stream_dir) / "entities.parquet"
        self.trace = Trace(trace_file, per_step={"duplicate_pursuits": duplicate_pursuits})
        self.prof = Profiler(cfg.run.profile)
        self.edge_net = self._make_edge_net()
        self.det_score = DetectionScore(self.world.target_ids, self.world.target_labels,   # scoring only
                                        min_range_m=cfg.sensors.camera.min_range_m + cfg.world.targets.size / 2)
        self.entity_log = EntityLog(self.world.target_labels, cfg.scene.object_gate_m,   # scoring only
                                    entities_file)
        self.snapshots = SnapshotTaker(cfg.run.snapshot_every, cfg.run.snapshot_robot)
        self.fix_errors: list[float] = []   # scoring only: each position fix's z against the truth

    # ------------------------------------------------------------------ setup

    def _new_knowledge(self, owner: int) -> Knowledge:
        cfg = self.cfg
        grid = OccupancyGrid(cfg.world.size, cfg.coordination.grid_cell_m)
        searched = None
        if cfg.run.mode != "oracle" and cfg.coordination.searched_range_m > 0:   # oracle: one map
            searched = SearchedLayer(grid, self.camera.K.hfov, cfg.coordination.searched_range_m)
        return Knowledge(grid, ObjectTable(owner, cfg.scene.object_gate_m, cfg.scene.object_gate_sigmas,
                                                  cfg.scene.object_gate_max_m), searched=searched)

    def _make_agents(self) -> list[Agent]:
        cfg = self.cfg
        mode = cfg.run.mode
        shared = self._new_knowledge(0) if mode == "oracle" else None
        agents = []
        for i, robot in enumerate(self.robots):
            rays = ColumnRays(self.camera.K, robot.cam_x, robot.cam_z, cfg.sensors.camera.max_range_m,
                              self_radius=cfg.robot.radius, free_range=cfg.perception.detect_range_m)
            agents.append(Agent(i, cfg, shared or self._new_knowledge(i), rays, self.layout.depot))
        return agents

    def _make_detector(self):
        """The colour detector realistic robots (and raw receivers) use; never the mask."""
        if self.cfg.perception.mode == "ideal" and self.cfg.run.mode != "raw":
            return None
        from testbed.perception.colour_detect import ColourDetector
        from testbed.sim.world import label_colour

        labels = sorted(set(self.world.target_labels))
        return ColourDetector(labels, {lb: label_colour(lb) for lb in labels},
                              max_range=self.cfg.perception.detect_range_m)

    def _make_edge_net(self):
        """PiDiNet for the semantic talkers (realistic perception), built with the episode:
        loading torch and the weights costs seconds, once, and is not a camera frame's cost."""
        p = self.cfg.perception
        if self.cfg.run.mode != "semantic" or p.mode == "ideal" or p.edge_model == "canny":
            return None
        from testbed.perception.pidinet import EdgeDetector

        return EdgeDetector(p.edge_model, threads=self.cfg.run.threads, precision=p.edge_precision)

    def _make_sensing(self) -> list:
        from testbed.sensing import IdealSensing, RealisticSensing

        if self.cfg.perception.mode == "ideal":
            return [IdealSensing(rb, self) for rb in self.robots]
        return [RealisticSensing(rb, self, i, rng, self.detector)
                for i, (rb, rng) in enumerate(zip(self.robots, self.seeds.robots))]

    def _make_radio(self) -> None:
        """Semantic and raw modes talk over the radio; oracle and none do not."""
        self.radio = None
        if self.cfg.run.mode not in ("semantic", "raw"):
            return
        from testbed.comms.radio import Radio
        from testbed.comms.talkers import RawTalker, SemanticTalker
        from testbed.perception.anchors import SparseAnchors
        from testbed.scene.fusion import Fusion
        from testbed.scene.shared_scene import SharedScene

        cfg = self.cfg
        raw = cfg.run.mode == "raw"
        self.radio = Radio(cfg, len(self.agents), self.seeds.channel, fifo=raw,
                           log_path=self.stream_dir / "packets.parquet" if self.stream_dir else None)
        p = cfg.perception
        self.anchors = SparseAnchors(p.anchor_voxel_m, p.anchor_budget, max_range=cfg.sensors.camera.max_range_m)
        self.talkers, self.fusions = [], []
        for a, rb in zip(self.agents, self.robots):
            if raw:
                talker = RawTalker(a, self.radio, cfg, self.camera.K)
                raw_rays = ColumnRays(talker.K, rb.cam_x, rb.cam_z, cfg.sensors.camera.max_range_m,
                                      col_stride=1, self_radius=cfg.robot.radius,
                                      free_range=cfg.perception.detect_range_m)
                self.fusions.append(Fusion(a, talker, self.detector, raw_rays))
            else:
                talker = SemanticTalker(a, self.radio, cfg)
                a.know.scene = SharedScene(cfg.scene, cfg.world.size,
                                           estimated_poses=cfg.perception.mode == "realistic")
                self.fusions.append(Fusion(a, talker))
            self.talkers.append(talker)

    # ------------------------------------------------------------------ loop

    def run(self) -> EpisodeResult:
        cfg = self.cfg
        r = cfg.rates
        ticks = max(int(round(r.step_s * r.control_hz)), 1)
        dt = r.step_s / ticks
        substeps = max(int(round(r.physics_hz * dt)), 1)
        dt_physics = dt / substeps
        cam_period = 1.0 / cfg.sensors.camera.rate_hz
        n_targets = len(self.world.target_ids)
        discovered_step = [-1] * n_targets
        delivered_step = [-1] * n_targets
        distance = np.zeros(len(self.robots))
        prev_xy = np.array([rb.true_pose()[:2] for rb in self.robots])
        true_paths = [Rows(2) for _ in prev_xy]
        est_paths = [Rows(2) for _ in prev_xy]
        for xy, true_path, est_path in zip(prev_xy, true_paths, est_paths):
            true_path.append(*xy)
            est_path.append(*xy)
        next_cam = 0.0
        t = 0.0
        wall0 = time.perf_counter()
        step = 0
        if self.observer:
            self.observer.on_world(self.layout, self.camera.K)
        for step in range(1, cfg.run.max_steps + 1):
            self._faults(step, t)
            for _ in range(ticks):
                ranges = self.proximity.read([rb.true_pose() for rb in self.robots], self.robot_ids)
                for a, rb, rg in zip(self.agents, self.robots, ranges):
                    a.proximity = rg
                    rb.command(*a.control(t, dt))
                with self.prof.stage("physics"):
                    for _ in range(substeps):
                        for rb in self.robots:
                            rb.actuate(dt_physics)
                        self.world.step(1)
                t += dt
                with self.prof.stage("ekf"):
                    for a, sense in zip(self.agents, self.sensing):
                        a.pose, a.cov = sense.control_tick(dt)
                xy = np.array([rb.true_pose()[:2] for rb in self.robots])
                distance += np.hypot(*(xy - prev_xy).T)
                prev_xy = xy
                if t + 1e-9 >= next_cam:
                    next_cam += cam_period
                    self._camera_round(t, step, discovered_step)
                self._act(t, step, delivered_step)
            self._share(t, step)
            with self.prof.stage("planning"):
                for a in self.agents:
                    a.decide(t)
            if self.observer:
                self.observer.on_step(step, t, self.agents, self.robots, self.radio, self.world)
            for i, (a, rb) in enumerate(zip(self.agents, self.robots)):
                tx, ty, tth = rb.true_pose()
                true_paths[i].append(tx, ty)
                est_paths[i].append(*a.pose[:2])
                sd = np.sqrt(np.clip(np.diag(a.cov), 0.0, None))   # the filter's own belief
                self.trace.add(step=step, t=t, robot=i, x_true=tx, y_true=ty, yaw_true=tth,
                               x_est=a.pose[0], y_est=a.pose[1], yaw_est=a.pose[2],
                               sd_x_est=float(sd[0]), sd_y_est=float(sd[1]), sd_yaw_est=float(sd[2]), state=a.state,
                               target=-1 if a.target is None else a.target,
                               target_truth=self._truth_of(a),
                               carrying=self.carry.carried_by(i) is not None,
                               events=";".join(a.events),
                               discovered=sum(s >= 0 for s in discovered_step),
                               delivered=self.carry.delivered_count)
                a.events = []
            self.trace.end_step()
            self._log_scene(step)
            if self.progress:
                self.progress(step, self.carry.delivered_count, n_targets)
            if cfg.run.stop_when_done and self.carry.delivered_count == n_targets:
                break
        self.snapshots.maybe(step, self.agents, self.robots, last=True)
        wall = time.perf_counter() - wall0
        metrics = self._metrics(step, t, distance, discovered_step, delivered_step, wall)
        if self.prof.enabled:
            metrics["profile"] = self.prof.summary()
        self.world.close()
        return EpisodeResult(metrics, self.trace, self.layout,
                             [pth.array() for pth in true_paths], [pth.array() for pth in est_paths],
                             extras={"entities": self.entity_log, "snapshots": self.snapshots.items,
                                     "packets": self.radio.log if self.radio else None})

    def _log_scene(self, step: int) -> None:
        """Scoring: every robot's object table (entities.parquet); scene snapshots when due."""
        with self.prof.stage("scene_log"):
            self.entity_log.record(step, self.agents, self.world.target_positions(), self.carry.on_floor())
            self.snapshots.maybe(step, self.agents, self.robots)

    def _camera_round(self, t: float, step: int, discovered_step: list[int]) -> None:
        batch = []
        for i, (a, rb, sense) in enumerate(zip(self.agents, self.robots, self.sensing)):
            if not a.alive:
                continue
            eye, R = rb.camera_eye()
            with self.prof.stage("render"):
                frame = self.camera.render(eye, R, t)
            seen = sense.camera(frame, eye, a)
            if self.observer:
                self.observer.on_frame(i, step, t, eye, R, seen)
            self._score_discovery(seen.detections, step, discovered_step)
            self.det_score.add(frame.seg, eye, self.world.target_positions(), self.carry.on_floor(),
                               seen.detections, a.pose, rb.true_pose())
            with self.prof.stage("mapping"):
                a.on_frame(seen.depth, seen.detections, t, targets=seen.targets, teammates=seen.teammates)
            batch.append((i, frame, seen))
        if self.radio is not None and batch:
            self._feed_talkers(batch, t)

    def _score_discovery(self, dets: list[Detection], step: int, discovered_step: list[int]) -> None:
        """Ground truth, for scoring only: which true target each detection found."""
        truth = self.world.target_positions()
        for d in dets:
            k = d.truth
            if k < 0:
                gap = np.hypot(truth[:, 0] - d.xyz[0], truth[:, 1] - d.xyz[1])
                same = np.array([lb == d.label for lb in self.world.target_labels])
                gap[~same] = np.inf
                k = int(np.argmin(gap)) if gap.size and gap.min() < DISCOVERY_GATE_M else -1
            if k >= 0 and discovered_step[k] < 0:
                discovered_step[k] = step

    def _faults(self, step: int, t: float) -> None:
        """Fault injection from config: a robot dies (stops, drops its load, falls silent)."""
        f = self.cfg.faults
        if f.kill_step < 0 or not 0 <= f.kill_robot < len(self.agents):
            return
        a = self.agents[f.kill_robot]
        due = step == f.kill_step or (f.kill_holding and step > f.kill_step)
        if a.alive and due and (not f.kill_holding or a.target is not None):
            held = a.state   # "fetch" (a claim) or "carry" (a load) when kill_holding
            a.alive, a.state = False, "dead"
            a.events.append(f"killed:{held}:{a.target if a.target is not None else -1}")
            self.robots[f.kill_robot].stop()
            self.carry.drop(f.kill_robot)

    def _edge_probabilities(self, batch) -> list[np.ndarray]:
        """Edge maps for a camera round: PiDiNet on the noisy RGB of every robot at once
        (realistic), or the ground-truth edges from segmentation and depth (ideal)."""
        from testbed.perception.edges import canny_edges, gt_edges

        p = self.cfg.perception
        if p.mode == "ideal":
            return [gt_edges(f.seg, f.depth, self.camera.K).astype(np.float32) for _, f, _ in batch]
        if p.edge_model == "canny":
            return [canny_edges(s.rgb) for _, _, s in batch]
        return list(self.edge_net.predict(np.stack([s.rgb for _, _, s in batch])))

    def _feed_talkers(self, batch, t: float) -> None:
        if self.cfg.run.mode == "raw":
            for i, _frame, seen in batch:
                self.talkers[i].on_frame(seen.rgb, seen.depth)
            return
        with self.prof.stage("edges"):
            probs = self._edge_probabilities(batch)
        for (i, frame, seen), prob in zip(batch, probs):
            self._relocalize(i, t, self._feed_talker(i, seen, prob))

    def _feed_talker(self, i: int, seen, prob: np.ndarray) -> np.ndarray:
        """The semantics this frame adds to robot i's next messages; returns its anchors."""
        from testbed.perception.edges import bev_cells_to_world, edge_bev

        talker, a, rb = self.talkers[i], self.agents[i], self.robots[i]
        static = np.where(seen.targets | seen.teammates, np.nan, seen.depth)
        p = self.cfg.perception
        with self.prof.stage("anchors"):   # the frame's floor fit serves its edges too
            level = self.anchors.levelling(static, self.camera.K, rb.cam_x, rb.cam_z, stride=2)
            pts, conf = self.anchors.extract(static, self.camera.K, a.pose, rb.cam_x, rb.cam_z, stride=2,
                                             levelling=level)
            talker.on_anchors(pts, conf)
            a.know.scene.add_own_anchors(pts, conf, a.cov)
        with self.prof.stage("edges"):
            mask, origin = edge_bev(prob, static, self.camera.K, a.pose, rb.cam_x, rb.cam_z, p.edge_threshold,
                                    grid=p.edge_grid, cell=p.edge_cell_m, levelling=level)
            cells = bev_cells_to_world(mask, origin, p.edge_cell_m)
            if self.observer:
                self.observer.on_edges(i, prob, mask, cells)
            talker.on_edges(cells)
            a.know.scene.add_edges(cells)
        return pts

    def _relocalize(self, i: int, t: float, anchors: np.ndarray) -> None:
        """Robot i's position fix from its teammates' anchors (scene/relocalize.py), when due;
        anchors: what it placed from this frame."""
        a = self.agents[i]
        reloc = a.know.scene.relocalizer
        if reloc is None:
            return
        reloc.add_own(anchors, a.cov, fixed=bool(np.any(a.fix_shift)))
        if not reloc.due(t, a.cov):
            return
        with self.prof.stage("fusion"):
            fix = reloc.fix(t, anchors, a.pose[:2], a.cov)
            if fix is not None:
                self.fix_errors.append(float(np.hypot(*(fix.z - self.robots[i].true_pose()[:2]))))
                before, cov_before = np.array(a.pose[:2]), a.cov
                self.sensing[i].position_fix(fix, a)
                moved = np.array(a.pose[:2]) - before
                a.fix_shift = a.fix_shift + moved
                a.know.scene.position_fixed(moved, cov_before)
                a.events.append(f"fix:{fix.shift[0]:+.2f}:{fix.shift[1]:+.2f}")

    def _act(self, t: float, step: int, delivered_step: list[int]) -> None:
        for i, a in enumerate(self.agents):
            if a.want_pickup:
                e = a.know.objects.get(a.target)
                k = self.carry.try_pickup(i, e.label, self.cfg.robot.reach_m)
                a.picked_up(t) if k is not None else a.pickup_failed()
            if a.want_deliver:
                k = self.carry.deliver(i)
                if k is not None:
                    delivered_step[k] = step
                    a.delivered(t)
                else:
                    a.want_deliver = False

    def _share(self, t: float, step: int) -> None:
        """Oracle: every robot's pose, load and goal reach everyone, instantly. Semantic and
        raw: each robot posts what its talker decides, the radio carries what fits and
        survives, and each receiver fuses what it got."""
        mode = self.cfg.run.mode
        if mode == "oracle":
            for a in self.agents:
                if a.alive:
                    a.know.teammates[a.id] = Teammate(tuple(a.pose[:2]), t, a.busy(), a.goal, heard=t)
        if self.radio is None:
            for a in self.agents:
                a.take_touched(), a.take_status_news()
            return
        with self.prof.stage("events_codec"):
            for a, talker in zip(self.agents, self.talkers):
                if not a.alive:
                    continue
                if mode == "raw":
                    talker.step(t, step)
                else:
                    talker.step(t)
        positions = np.array([rb.true_pose()[:2] for rb in self.robots])
        with self.prof.stage("channel"):
            delivered = self.radio.step(step, positions)
        with self.prof.stage("fusion"):
            for receiver, sender, msg in delivered:
                if self.agents[receiver].alive:
                    self.fusions[receiver].apply(sender, msg, t)

    # ------------------------------------------------------------------ scoring

    def _truth_of(self, a: Agent) -> int:
        """Scoring: the true target (index) the robot's target entity stands for, -1 none."""
        e = a.know.objects.get(a.target) if a.target is not None else None
        if e is None:
            return -1
        best, best_d = -1, DISCOVERY_GATE_M
        for k, (x, y, label) in enumerate(self.layout.targets):
            d = math.hypot(e.x - x, e.y - y)
            if label == e.label and d < best_d:
                best, best_d = k, d
        return best

    def _scene_metrics(self) -> dict:
        from testbed.scoring import quality, trace_checks

        truth = self.layout.targets
        wall = self.cfg.world.wall_height
        ents = [list(a.know.objects.entities.values()) for a in self.agents]
        out = {
            "object_error_m": _median([quality.object_error_m(e, truth) for e in ents]),
            "duplicate_entities": int(max(quality.duplicate_entities(e, truth) for e in ents)),
            "duplicate_pursuits": int(self.trace.totals()["duplicate_pursuits"]),
            **trace_checks.trace_metrics(self.entity_log.metric_columns()),
        }
        scenes = [(a.know.scene, ents[i]) for i, a in enumerate(self.agents) if a.know.scene is not None]
        if scenes:
            scored = [(s.anchors()[0], e) for s, e in scenes if len(s.anchors()[0])]
            out["anchor_error_m"] = _median([quality.anchor_error_m(p, self.layout, wall) for p, e in scored])
            fitted = [quality.fitted_errors(p, e, truth, self.layout, wall) for p, e in scored]
            for k in ("anchor_error_fitted_m", "object_error_fitted_m"):
                out[k] = _median([f[k] for f in fitted])
            out["edge_iou"] = _median([quality.edge_iou(s.edge_cells(), self.layout, self.cfg.scene.edge_cell_m)
                                       for s, _ in scenes])
            if scenes[0][0].relocalizer is not None:   # cooperative localization (scene/relocalize.py)
                out["position_fixes_by_robot"] = [s.relocalizer.accepted for s, _ in scenes]
                # how far each fix's measurement was from the true position (a wrong fix is one
                # that registered a view at a wrong offset, e.g. on repeating structure)
                out["position_fix_error_median_m"] = _median(self.fix_errors)
                out["position_fix_error_max_m"] = max(self.fix_errors) if self.fix_errors else None
        return out

    def _ate_metrics(self) -> dict:
        per = [s.ate() for s in self.sensing]
        if not per or not per[0]:
            return {}
        out = {}
        for k in ("ekf", "odom", "dead_reckoning", "icp"):
            vals = [p[k] for p in per]
            out[f"ate_{k}_m"] = float(np.sqrt(np.mean(np.square(vals))))
            out[f"ate_{k}_m_by_robot"] = vals
        return out

    def _comm_bits(self):
        if self.radio is not None:
            return int(self.radio.bits_sent)
        return 0 if self.cfg.run.mode == "none" else None  # oracle shares memory, encodes nothing

    def _metrics(self, steps, t, distance, discovered_step, delivered_step, wall) -> dict:
        cfg = self.cfg
        n = len(self.world.target_ids)
        lat = [d - s for s, d in zip(discovered_step, delivered_step) if s >= 0 and d >= 0]
        return {
            "world": cfg.world.name, "mode": cfg.run.mode, "perception": cfg.perception.mode,
            "robots": cfg.run.robots, "seed": cfg.run.seed,
            "completed": self.carry.delivered_count == n, "steps": steps, "sim_time_s": round(t, 6),
            "targets_total": n, "targets_delivered": self.carry.delivered_count,
            "distance_m": float(distance.sum()), "distance_m_by_robot": [float(x) for x in distance],
            "comm_bits": self._comm_bits(),
            "comm_bits_by_kind": self.radio.bits_by_section() if self.radio else {},
            "packets_rejected": self.radio.rejected() if self.radio else {},
            **(self.radio.log.metrics() if self.radio else {}),
            "discovery_step": discovered_step, "delivery_step": delivered_step,
            "discovery_to_delivery_steps": float(np.median(lat)) if lat else None,
            "explored_fraction": float(np.mean([a.know.grid.explored_fraction() for a in self.agents])),
            **self._ate_metrics(),
            **self._scene_metrics(),
            **self.det_score.metrics(),
            "wall_s": wall,
        }
