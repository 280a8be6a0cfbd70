"""One robot's loop: perceive into its own map and object table, decide (claim, explore,
fetch, carry), follow its path. It acts on the pose it believes; the episode does the physics
and tells it when a pickup or a delivery really happened."""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from testbed.config import Config
from testbed.coordination import allocation, explore, planner
from testbed.coordination.controller import pure_pursuit
from testbed.geometry import wrap_angle as wrap
from testbed.coordination.grid import OccupancyGrid
from testbed.perception.detection import Detection
from testbed.perception.mapping import ColumnRays
from testbed.scene.objects import ObjectTable
from testbed.scene.teammates import Teammate
from testbed.sensors.proximity import ANGLES as RING_ANGLES
from testbed.types import Status

STUCK_WINDOW_S = 8.0
STUCK_DIST_M = 0.3
BACKOFF_S = 1.5
MISS_LIMIT = 3
LOOK_M = 2.5              # a known box this near the camera, in view and not hidden, is seen
LOOK_BEARING = 0.6        # rad either side of the heading (the half field of view is 0.84)
OCCLUSION_MARGIN_M = 0.3  # an obstacle this much nearer than the box hides it
UNREACHABLE_LIMIT = 5
SAFETY_HALF_ANGLE = 0.8   # rad either side of the direction of travel
SAFETY_STOP_M = 0.12      # free range left before the body touches
SAFETY_SLOW_M = 0.5
SAFETY_SLOW_V = 0.25
PICKUP_AT = 0.8          # try a pickup inside this fraction of the reach
FINAL_APPROACH_M = 1.2
SKIP_S = 30.0
TEAMMATE_BLOCK_M = 0.45    # planning: a path this close to a teammate's centre would touch it
TEAMMATE_SOFT_M = 1.0      # ... and within this much it costs extra
TEAMMATE_SOFT_COST = 4.0
BOX_SOFT_M = 0.7           # planning: boxes on the floor (left out of the map) cost extra this close
LOST_LOAD_SLACK_M = 1.0    # a dropped load lies 0.6 m behind its holder, heard of a moment before
MAKE_WAY_M = 2.5           # an idle robot this close to a busy teammate gets out of its way:
CLEAR_OF_BUSY_M = 3.5      # to the nearest place this far from every busy one, off the depot
STANDOFF_S = 3.0           # held up this long by a teammate in my lane: a standoff, resolve it
BLOCKER_AHEAD_M = 1.2      # a teammate this near ahead in my lane is what holds me up
YIELD_BLOCK_M = 1.0        # the yielder plans around this disk at the blocker (an aisle is 1.8 m)
WALL_BLOCK_M = 0.5         # stuck with no teammate near: this disk ahead of me is planned around
CLEAR_OF_BLOCK_M = 2.0     # ... or, with no other way, waits this far from the blocker
BLOCK_S = 8.0              # how long such a disk stays in my plans
DETOUR_SLACK_M = 5.0       # a way round this much dearer than the blocked way: wait aside instead
WAIT_WINDOW_S = 15.0       # the robot with right of way gives the yielder one standoff in this long


@dataclass
class Knowledge:
    """What a robot knows; in oracle mode one Knowledge is shared by the whole team."""
    grid: OccupancyGrid
    objects: ObjectTable
    teammates: dict[int, Teammate] = field(default_factory=dict)
    scene: object = None    # SharedScene (semantic mode): fused anchors and edges, frame alignment
    searched: object = None  # SearchedLayer: where teammates' cameras looked (not in oracle mode)
    shared: bool = False     # one Knowledge for the whole team: one frame, nothing to re-gate


def turn_limit(cfg: Config) -> float:
    """Fastest commanded turn. A robot that localizes from its camera turns no more than
    estimation.max_turn_per_frame_rad between two frames: KISS-ICP on an 80 degree view loses
    the overlap with its local map beyond that, and the filter is left with the odometry's
    turn slip (measured: 2 rad/s turns at 2 Hz gave 10-15 degrees of heading error in 50 s)."""
    w = cfg.robot.max_omega
    if cfg.perception.mode == "realistic" and cfg.estimation.icp_enabled:
        w = min(w, cfg.estimation.max_turn_per_frame_rad * cfg.sensors.camera.rate_hz)
    return w


class Agent:
    def __init__(self, rid: int, cfg: Config, knowledge: Knowledge, rays: ColumnRays, depot):
        self.id = rid
        self.cfg = cfg
        self.co = cfg.coordination
        self.know = knowledge
        self.rays = rays
        self.depot = depot
        self.alive = True
        self.state = "explore"          # explore | fetch | carry | idle
        self.target: int | None = None  # entity id being fetched or carried
        self.goal: tuple[float, float] | None = None
        self.path: np.ndarray | None = None
        self.last_plan_t = -np.inf
        self.blacklist: list[tuple[float, float, float]] = []
        self.pose = (0.0, 0.0, 0.0)
        self.history: deque = deque(maxlen=int(STUCK_WINDOW_S * cfg.rates.control_hz) + 2)  # (t, x, y)
        self.backoff_until = -1.0
        self.front_clear = np.inf
        self.proximity: np.ndarray | None = None   # free range per ray of the ring, this tick
        self.misses = 0
        self.misses_of: dict[int, int] = {}   # entity -> frames in a row it should show and did not
        self.unreachable = 0
        self.skip_until: dict[int, float] = {}   # targets this robot passes over for a while
        self.events: list[str] = []     # what happened this step, for the trace
        self.want_pickup = False
        self.want_deliver = False
        self.touched: set[int] = set()    # entities this robot observed since its last message
        self.status_news: list[int] = []  # entities whose status this robot changed
        self.cov = np.zeros((3, 3))
        self.fix_shift = np.zeros(2)   # the sum of my position fixes so far (scene/relocalize.py)
        self.last_t = 0.0
        self.max_omega = turn_limit(cfg)
        self.final_approach = False   # this tick: driving up to the target to pick it up
        self.blocks: list[tuple[float, float, float, float]] = []   # (x, y, radius, until) planned around
        self.waited_for: dict[int, float] = {}   # teammate -> when I last let it go first

    def pose_cov(self) -> np.ndarray:
        return self.cov

    def take_touched(self) -> set[int]:
        out, self.touched = self.touched, set()
        return out

    def take_status_news(self) -> list[int]:
        out, self.status_news = self.status_news, []
        return list(dict.fromkeys(out))

    # ------------------------------------------------------------------ perception

    def on_frame(self, depth: np.ndarray, detections: list[Detection], t: float,
                 targets: np.ndarray | None = None, teammates: np.ndarray | None = None) -> None:
        """Map the frame and fuse its detections. Pixels of targets and of teammates are left
        out of the map (they move, and targets must stay reachable); teammates still count
        for the safety stop. While the filter doubts its heading (the Manhattan heading found
        it off and widened its variance), a detection whose placement that doubt moves by more
        than scene.sighting_max_heading_spread_m is not fused, and no box is judged absent:
        one such sighting, 1.7 m off at 5 m with the heading 0.22 rad wrong, took a teammate's
        entity of the box away from it (2x noise, seed 4)."""
        if targets is not None and targets.any():
            depth = np.where(targets, np.nan, depth)
        self.front_clear = self.rays.front_clearance(depth, self.cfg.robot.radius + 0.05)
        depth_with_mates = depth
        if teammates is not None and teammates.any():
            depth = np.where(teammates, np.nan, depth)
        r = self.rays.rays(depth, self.pose)
        self.know.grid.integrate_rays(r.origin, r.ends, r.hit)
        limit = self.cfg.scene.sighting_max_heading_spread_m
        sd_yaw = math.sqrt(max(float(self.cov[2, 2]), 0.0))
        x, y, _ = self.pose
        for det in detections:
            if math.hypot(det.xyz[0] - x, det.xyz[1] - y) * sd_yaw > limit:
                continue   # placed by a heading the filter doubts: a correction may soon move it
            e, new = self.know.objects.observe(det.label, det.xyz, det.sigma, t)
            self.touched.add(e.id)
            if new:
                self.events.append(f"discover:{e.id}")
        if LOOK_M * sd_yaw <= limit:
            self._check_absent(detections, depth_with_mates)

    def _check_absent(self, detections: list[Detection], depth: np.ndarray) -> None:
        """Boxes I know of that this frame should show and does not: near, in view and not
        hidden (the nearest obstacle in that column is beyond them), with no detection of
        their label within a metre. After MISS_LIMIT such frames in a row a box is gone:
        my target (released, the task dropped), or another entity, which is then most often
        the second report of one box from a drifted frame (the box itself is seen where the
        other entity is) or a box a teammate has taken. Unless a teammate claims it, it is
        announced as absent, so the team stops going there; a box seen again later comes
        back (ObjectTable.observe)."""
        objs = self.know.objects
        x, y, th = self.pose
        cx, cy = x + self.rays.cam_x * math.cos(th), y + self.rays.cam_x * math.sin(th)
        seen_now, hidden = set(), None
        for e in list(objs.entities.values()):
            if e.status >= Status.CARRIED or e.id in objs.gone:
                continue
            d = math.hypot(e.x - cx, e.y - cy)
            bearing = wrap(math.atan2(e.y - cy, e.x - cx) - th)
            if d > LOOK_M or abs(bearing) > LOOK_BEARING:
                continue
            if hidden is None:
                hidden = self.rays.obstacle_range(depth)
            col = int(np.argmin(np.abs(self.rays.angle - bearing)))
            if hidden[col] < d - OCCLUSION_MARGIN_M:
                continue
            seen_now.add(e.id)
            if any(det.label == e.label and math.hypot(det.xyz[0] - e.x, det.xyz[1] - e.y) < 1.0
                   for det in detections):
                self.misses_of.pop(e.id, None)
                continue
            self.misses_of[e.id] = self.misses_of.get(e.id, 0) + 1
            if self.misses_of[e.id] >= MISS_LIMIT:
                self._gone(e)
        # a miss counts only in frames in a row
        self.misses_of = {i: n for i, n in self.misses_of.items() if i in seen_now}

    def _gone(self, e) -> None:
        objs = self.know.objects
        objs.gone.add(e.id)
        self.misses_of.pop(e.id, None)
        self.events.append(f"gone:{e.id}")
        if e.id == self.target:
            self._release(e.id, self.last_t)   # tells the team it is absent (status_message)
            self._drop_task()
        elif e.claimer < 0:
            self.status_news.append(e.id)      # absent (talkers.status_message)

    # ------------------------------------------------------------------ decisions

    def busy(self) -> bool:
        return self.state in ("fetch", "carry")

    def _drop_task(self) -> None:
        self.state, self.target, self.goal, self.path, self.misses = "explore", None, None, None, 0
        self.want_pickup = self.want_deliver = False

    def decide(self, t: float) -> None:
        """Once per step: claims, goal choice, and replanning when due."""
        if not self.alive:
            return
        self.last_t = t
        objs = self.know.objects
        due = t - self.last_plan_t >= self.co.replan_s   # only _plan moves last_plan_t
        if due and not self.know.shared:
            self._regate_objects()   # a shared table has no frames between robots
        self._lapse_claims(t)
        self._orphan_claims(t)
        if self.state == "fetch":
            e = objs.get(self.target)
            if e is not None:
                self.target = e.id   # follow a merge of duplicate ids
            if e is None or e.id in objs.gone or e.status >= Status.DELIVERED or e.claimer != self.id:
                self.events.append(f"abandon:{self.target}")
                self._drop_task()
        if self.state in ("explore", "idle"):
            self._try_claim(t)
        if due or self.path is None:   # after the fetch check, which may have dropped the path
            self._plan(t)

    def _regate_objects(self) -> None:
        """Size the object gate between frames from how far apart they may be now (my
        covariance and each teammate's latest), and look again for copies of one box."""
        covs = {j: m.cov for j, m in self.know.teammates.items() if m.cov is not None}
        self.know.objects.regate({**covs, self.id: self.cov[:2, :2].copy()})

    def _release(self, eid: int, t: float) -> None:
        """Give up my claim and tell the team, so nobody waits for me."""
        e = self.know.objects.get(eid)
        if e is not None and e.claimer == self.id and e.status < Status.DELIVERED:
            self.know.objects.release(e, t)
            self.status_news.append(e.id)
            self.events.append(f"release:{e.id}")

    def _orphan_claims(self, t: float) -> None:
        """Claims in my name that I am not acting on (an echo of an old claim): release."""
        for e in list(self.know.objects.entities.values()):
            if e.claimer == self.id and e.status < Status.DELIVERED and e.id != self.target:
                self._release(e.id, t)

    def _lapse_claims(self, t: float) -> None:
        """A claim or a load whose holder has been silent too long returns to the pool; a lost
        load is looked for where its holder was last heard of."""
        timeout = self.co.claim_timeout_s
        objs = self.know.objects
        for e in list(objs.entities.values()):
            if objs.entities.get(e.id) is not e:   # folded into a twin earlier in this loop
                continue
            if e.claimer < 0 or e.claimer == self.id or e.status >= Status.DELIVERED:
                continue
            mate = self.know.teammates.get(e.claimer)
            last = mate.heard if mate is not None else e.stamp
            if t - last > timeout:
                objs.release(e, t)
                self.events.append(f"lapse:{e.id}")
                if e.status == Status.CARRIED and mate is not None:
                    e.x, e.y = mate.xy
                    objs.absorb_twin(e, slack_m=LOST_LOAD_SLACK_M)  # seen there already?

    def _try_claim(self, t: float) -> None:
        objs = self.know.objects
        open_ = {i: (e.x, e.y) for i, e in objs.open_targets().items() if self.skip_until.get(i, -1) < t}
        if not open_:
            return
        robots = [allocation.Candidate(self.id, self.pose[:2], False)]
        robots += [allocation.Candidate(j, m.xy, m.busy) for j, m in self.know.teammates.items()
                   if j != self.id]
        tid = allocation.my_assignment(self.id, robots, open_, self.co.alpha, self.co.beta)
        if tid is None:
            return
        e = objs.entities[tid]
        # a dropped load stays "carried" (statuses never go back); it just gets a new holder
        objs.set_status(e, max(Status.CLAIMED, e.status), self.id, t)
        if e.claimer == self.id:
            self.state, self.target, self.path, self.misses = "fetch", tid, None, 0
            self.events.append(f"claim:{tid}")
            self.status_news.append(tid)

    def _others_xy(self) -> list[tuple[float, float]]:
        out = []
        for j, m in self.know.teammates.items():
            if j != self.id:
                out.append(m.xy)
                if m.goal is not None:
                    out.append(m.goal)
        return out

    def silent(self, mate: Teammate) -> bool:
        """Not heard from for the claim timeout: maybe dead, and then an obstacle."""
        return self.last_t - mate.heard > self.co.claim_timeout_s

    def _dynamic_cost(self, grid: OccupancyGrid, jams: bool = True) -> tuple[np.ndarray, np.ndarray] | None:
        """What moves or gets picked up, as obstacles for planning: a disk around each that
        no path enters (bodies would overlap) and a dearer ring that paths pass through only
        when there is no room beside it.
        - Teammates near me (or silent: maybe dead): TEAMMATE_BLOCK_M and TEAMMATE_SOFT_M. A
          hard block as wide as an aisle made robots meeting in one plan detours, drive back
          into range of each other and turn again, for hundreds of steps.
        - Boxes on the floor that I know of, but my own target: their pixels are left out of
          the map so that targets stay reachable, so without this a path ran through a box
          beside the one fetched, the safety ring stopped the robot and it replanned the same
          path for 120 steps (semantic, 4 robots, seed 1).
        - With jams, the disks a stuck-recovery plans around (self.blocks) while they last."""
        discs = [(m.xy, TEAMMATE_BLOCK_M, TEAMMATE_SOFT_M) for j, m in self.know.teammates.items()
                 if j != self.id and (math.dist(m.xy, self.pose[:2]) < 4.0 or self.silent(m))]
        box_block = self.cfg.robot.radius + self.cfg.world.targets.size / 2
        objs = self.know.objects
        discs += [((e.x, e.y), box_block, BOX_SOFT_M) for e in objs.entities.values()
                  if e.status < Status.CARRIED and e.id != self.target and e.id not in objs.gone
                  and math.dist((e.x, e.y), self.pose[:2]) < 6.0]
        if jams:
            discs += [((x, y), r, r + 0.5) for x, y, r, until in self.blocks if until > self.last_t]
        if not discs:
            return None
        cx, cy = grid.centres_xy
        blocked = np.zeros((grid.nx, grid.ny), bool)
        extra = np.zeros((grid.nx, grid.ny))
        for (x, y), block_m, soft_m in discs:
            d = np.hypot(cx - x, cy - y)
            blocked |= d < block_m
            extra = np.maximum(extra, np.where(d < soft_m, TEAMMATE_SOFT_COST, 0.0))
        return blocked, extra

    def _plan(self, t: float) -> None:
        grid = self.know.grid
        dynamic = self._dynamic_cost(grid)
        cost = planner.cell_costs(grid, self.co.inflate_m, *(dynamic or ()))
        cm = planner.plan_from(grid, self.pose[:2], cost)
        self.last_plan_t = t
        goal_cell = None
        if self.state == "fetch":
            e = self.know.objects.get(self.target)
            goal_cell = cm.nearest_reachable((e.x, e.y), self.cfg.robot.reach_m * 0.7)
            self.goal = (e.x, e.y)
        elif self.state == "carry":
            x0, y0, x1, y1 = self.depot
            slot = ((x0 + x1) / 2 + 0.4 * math.cos(self.id), (y0 + y1) / 2 + 0.4 * math.sin(self.id))
            goal_cell = cm.nearest_reachable(slot, 1.0, closest_to_centre=True)
            self.goal = slot
        else:
            goal = self._choose_frontier(grid, cm)
            if goal is None and self.blacklist:
                self.blacklist.clear()
                goal = self._choose_frontier(grid, cm)
            self.state = "explore" if goal is not None else "idle"
            self.goal = goal
            if goal is not None:
                goal_cell = (int(goal[0] / grid.cell), int(goal[1] / grid.cell))
            else:
                goal_cell = self._make_way(grid, cm)
        path = cm.path_to(goal_cell) if goal_cell is not None else None
        blocked = any(until > t for *_, until in self.blocks)
        if blocked and path is not None and self.state in ("fetch", "carry") \
                and cm.dist[goal_cell] > self._cost_without_blocks(grid, goal_cell) + DETOUR_SLACK_M:
            path = None   # the way round is far longer than waiting: a carrier once drove 10 m back
        if path is None and blocked:
            # a disk closed the only short way: wait my turn where I block nobody, or, when no
            # such place is reachable, drop the disks and take the way after all
            aside = self._aside(grid, cm)
            way_aside = cm.path_to(aside) if aside is not None else None
            if way_aside is not None:
                self.events.append("make-way")
                self.path = planner.simplify(way_aside)
                return
            self.blocks = []
            return self._plan(t)
        if path is None and self.state in ("fetch", "carry"):
            grid.forget()   # the map may hold stale obstacles: loosen it for the next plan
        if path is None and self.state == "fetch":
            self.events.append(f"unreachable:{self.target}")
            self.unreachable += 1
            if self.unreachable >= UNREACHABLE_LIMIT:
                self.skip_until[self.target] = t + SKIP_S
                self._release(self.target, t)
                self._drop_task()
                return self._plan(t)
        else:
            self.unreachable = 0
        self.path = planner.simplify(path) if path is not None else None

    def _cost_without_blocks(self, grid: OccupancyGrid, goal_cell) -> float:
        """What the way to goal_cell costs when I plan around no jam disk."""
        dynamic = self._dynamic_cost(grid, jams=False)
        cost = planner.cell_costs(grid, self.co.inflate_m, *(dynamic or ()))
        return float(planner.plan_from(grid, self.pose[:2], cost).dist[goal_cell])

    def _choose_frontier(self, grid: OccupancyGrid, cm):
        return explore.choose_frontier(grid, cm, self.co.frontier_min_cells, self._others_xy(),
                                       self.co.teammate_spread_m, self.blacklist,
                                       searched=self.know.searched, searched_penalty=self.co.searched_penalty_m)

    def _make_way(self, grid: OccupancyGrid, cm) -> tuple[int, int] | None:
        """Where an idle robot should go so that it blocks nobody, or None to stay. Idle
        robots stayed where exploration ended, often around the last carrier in an aisle: one
        could not plan past three of them for 250 steps (oracle, 6 robots, seed 2)."""
        busy = [m.xy for j, m in self.know.teammates.items() if j != self.id and m.busy and not self.silent(m)]
        if not busy or min(math.dist(b, self.pose[:2]) for b in busy) > MAKE_WAY_M:
            return None
        cx, cy = grid.centres_xy
        ok = np.isfinite(cm.dist)
        for x, y in busy:
            ok &= np.hypot(cx - x, cy - y) >= CLEAR_OF_BUSY_M
        x0, y0, x1, y1 = self.depot
        m = CLEAR_OF_BUSY_M / 2
        ok &= ~((cx > x0 - m) & (cx < x1 + m) & (cy > y0 - m) & (cy < y1 + m))
        if not ok.any():
            return None
        k = int(np.argmin(np.where(ok, cm.dist, np.inf)))
        self.events.append("make-way")
        return tuple(int(v) for v in np.unravel_index(k, ok.shape))

    def _aside(self, grid: OccupancyGrid, cm) -> tuple[int, int] | None:
        """The nearest reachable cell at least CLEAR_OF_BLOCK_M from every teammate disk I
        plan around: where a yielder waits while the teammate passes."""
        teammate_blocks = [(x, y) for x, y, r, until in self.blocks if until > self.last_t and r == YIELD_BLOCK_M]
        if not teammate_blocks:
            return None
        cx, cy = grid.centres_xy
        ok = np.isfinite(cm.dist)
        for x, y in teammate_blocks:
            ok &= np.hypot(cx - x, cy - y) >= CLEAR_OF_BLOCK_M
        if not ok.any():
            return None
        k = int(np.argmin(np.where(ok, cm.dist, np.inf)))
        return tuple(int(v) for v in np.unravel_index(k, ok.shape))

    # ------------------------------------------------------------------ control

    def control(self, t: float, dt: float) -> tuple[float, float]:
        """Wheel command (v, w) for this control tick, through the safety layer."""
        v, w = self._command(t, dt)
        if self.final_approach:   # the box ahead is the one to pick up: _approach minds it
            return v, w
        return self._safe(v), w

    def _safe(self, v: float) -> float:
        """Slow, then stop, for anything close in the direction of travel (ring sensor)."""
        if self.proximity is None or v == 0.0:
            return v
        ahead = 0.0 if v > 0 else np.pi
        diff = np.abs(wrap(RING_ANGLES - ahead))
        near = float(self.proximity[diff <= SAFETY_HALF_ANGLE].min())
        if near < SAFETY_STOP_M:
            return 0.0
        if near < SAFETY_SLOW_M:
            return float(np.clip(v, -SAFETY_SLOW_V, SAFETY_SLOW_V))
        return v

    def _command(self, t: float, dt: float) -> tuple[float, float]:
        self.final_approach = False
        if not self.alive:
            return 0.0, 0.0
        self.history.append((t, self.pose[0], self.pose[1]))
        if t < self.backoff_until:
            return -0.3, 0.6 * (1 if self.id % 2 else -1)
        blocker = self._blocker()
        # held up by a teammate in my lane for STANDOFF_S: no need to wait for the stuck window
        standoff = blocker is not None and self.path is not None \
            and self._moved_since(t - STANDOFF_S) < STUCK_DIST_M
        if standoff or self._stuck(t):
            self.events.append("stuck")
            self._recover(t, blocker)
            return 0.0, 0.0
        if self.state == "fetch":
            e = self.know.objects.get(self.target)
            d = math.hypot(e.x - self.pose[0], e.y - self.pose[1]) if e is not None else np.inf
            if d < self.cfg.robot.reach_m * PICKUP_AT:
                self.want_pickup = True
                return 0.0, 0.0
            if d < FINAL_APPROACH_M:
                self.final_approach = True
                return self._approach(e.x, e.y)
        if self.path is None:
            return 0.0, 0.0
        v, w, reached = pure_pursuit(self.pose, self.path, self.co.lookahead_m, self.cfg.robot.max_speed,
                                     self.max_omega, goal_tol=0.35)
        if self.state == "carry" and self._in_depot(margin=-0.3):
            self.want_deliver = True
            return 0.0, 0.0
        if reached:
            if self.state == "explore" and self.goal is not None:
                self.blacklist.append((*self.goal, 1.0))
            self.path = None
            self.last_plan_t = -np.inf
            return 0.0, 0.0
        v = self._yield(v)
        if self.front_clear < self.cfg.robot.radius + 0.25 and v > 0:
            v = 0.0
        return v, w

    def _approach(self, x: float, y: float) -> tuple[float, float]:
        """Last metre to a target: head straight for it, slowly."""
        alpha = wrap(math.atan2(y - self.pose[1], x - self.pose[0]) - self.pose[2])
        w = float(np.clip(2.0 * alpha, -self.max_omega, self.max_omega))
        v = 0.0 if abs(alpha) > 0.6 else 0.35 * math.cos(alpha)
        if self.front_clear < self.cfg.robot.radius + 0.1:
            v = 0.0
        return v, w

    def _in_lane(self, j: int, m: Teammate) -> float | None:
        """How far ahead teammate j is, if it is *in my lane* (within two body radii of my
        heading line, so two robots can pass side by side) and within BLOCKER_AHEAD_M."""
        if j == self.id:
            return None
        x, y, th = self.pose
        dx, dy = m.xy[0] - x, m.xy[1] - y
        ahead = math.cos(th) * dx + math.sin(th) * dy
        side = -math.sin(th) * dx + math.cos(th) * dy
        if 0.0 < ahead < BLOCKER_AHEAD_M and abs(side) < 2 * self.cfg.robot.radius:
            return ahead
        return None

    def _yield(self, v: float) -> float:
        """Slow for a teammate close ahead in my lane; the one without right of way gives way."""
        for j, m in self.know.teammates.items():
            ahead = self._in_lane(j, m)
            if ahead is not None and (not self._has_way(j) or ahead < 0.7):
                return min(v, 0.15 if ahead > 0.7 else 0.0)
        return v

    def _has_way(self, j: int) -> bool:
        """Right of way between me and teammate j, from what both know of each other: a
        robot with a task (fetch, carry) before one without, then the lower id. Both ends
        work it out the same way, so no message is needed to agree on it."""
        mate = self.know.teammates.get(j)
        mine, theirs = (self.busy(), -self.id), (bool(mate and mate.busy), -j)
        return mine > theirs

    def _blocker(self) -> int | None:
        """The nearest teammate ahead in my lane, if it is what holds me up."""
        best, best_d = None, np.inf
        for j, m in self.know.teammates.items():
            ahead = self._in_lane(j, m)
            if ahead is not None and ahead < best_d and not self.silent(m):
                best, best_d = j, ahead
        return best

    def _recover(self, t: float, blocker: int | None) -> None:
        """Out of a jam. Against a teammate the rule of way decides: the robot that has it
        keeps its path (the other is leaving), once per teammate in WAIT_WINDOW_S; the one
        without it, or one whose jam outlasted that, backs off and plans around a disk at the
        teammate, which closes an aisle, so it detours or, with no other way, waits its turn.
        With no teammate in the way (a wall, a box, a corner) it backs off and plans around
        a small disk ahead of it."""
        self.history.clear()
        if blocker is not None and self._has_way(blocker) \
                and t - self.waited_for.get(blocker, -np.inf) > WAIT_WINDOW_S:
            self.waited_for[blocker] = t   # it is leaving: keep my path and go when it has
            self.events.append("wait")
            return
        self.backoff_until = t + BACKOFF_S
        self.blocks = [b for b in self.blocks if b[3] > t]
        if blocker is not None:
            bx, by = self.know.teammates[blocker].xy
            self.blocks.append((bx, by, YIELD_BLOCK_M, t + BLOCK_S))
            self.events.append("yield")
        else:
            x, y, th = self.pose
            ahead = self.cfg.robot.radius + WALL_BLOCK_M / 2
            self.blocks.append((x + ahead * math.cos(th), y + ahead * math.sin(th), WALL_BLOCK_M, t + BLOCK_S))
            if self.state == "explore" and self.goal is not None:
                self.blacklist.append((*self.goal, 1.0))
        self.path = None

    def _moved_since(self, t0: float) -> float:
        """Farthest I have been since t0 from where I am now (inf with too short a history)."""
        h = self.history
        if not h or h[0][0] > t0 + 0.05:
            return np.inf
        return max(math.hypot(x - h[-1][1], y - h[-1][2]) for tt, x, y in h if tt >= t0 - 1e-6)

    def _stuck(self, t: float) -> bool:
        if self.path is None or not self.history or t < STUCK_WINDOW_S:
            return False
        old = self.history
        if old[-1][0] - old[0][0] < STUCK_WINDOW_S - 1e-6:
            return False
        moved = max(math.hypot(h[1] - old[-1][1], h[2] - old[-1][2]) for h in old)
        if moved < STUCK_DIST_M:
            self.history.clear()
            return True
        return False

    def _in_depot(self, margin: float) -> bool:
        x0, y0, x1, y1 = self.depot
        x, y = self.pose[:2]
        return x0 - margin <= x <= x1 + margin and y0 - margin <= y <= y1 + margin

    # ------------------------------------------------------------------ outcomes from the world

    def picked_up(self, t: float) -> None:
        e = self.know.objects.get(self.target)
        self.know.objects.set_status(e, Status.CARRIED, self.id, t)
        e.claimer = self.id
        self.status_news.append(e.id)
        self.state, self.path, self.want_pickup = "carry", None, False
        self.events.append(f"pickup:{self.target}")

    def pickup_failed(self) -> None:
        self.want_pickup = False
        self.misses += 1
        if self.misses >= MISS_LIMIT * 2:
            self.know.objects.gone.add(self.target)
            self._drop_task()
        else:
            self.path = None

    def delivered(self, t: float) -> None:
        e = self.know.objects.get(self.target)
        self.know.objects.set_status(e, Status.DELIVERED, self.id, t)
        self.status_news.append(e.id)
        self.events.append(f"deliver:{self.target}")
        self.want_deliver = False
        self._drop_task()
