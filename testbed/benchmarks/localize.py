"""Localization benchmark: one robot drives a fixed route through a world on its TRUE pose
(this measures localization, not navigation) while wheel odometry, KISS-ICP on the noisy
depth camera and the pose EKF estimate where it is.

The route snakes through the lanes of the layout: below the first shelf row, along every aisle
between rows, above the last row, joined at the east and west ends. Each leg is planned on the
true footprints (obstacles, targets, walls) so scattered pillars and pallets are driven around,
then the whole route is cut (or extended by driving it back) to `route_m` metres.

Per seed: ATE RMSE and final drift of EKF, wheel odometry, dead reckoning (the wheels'
distance with the gyro's heading: what the EKF predicts with) and ICP against the truth
(sampled at the control rate, no alignment: every estimate starts at the known start pose),
and the cost of each per-frame stage (render, depth noise, back-projection, ICP, EKF) by
time.perf_counter.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from testbed.geometry import wrap_angle

ICP_STRIDE = 2          # every second pixel, as in testbed.sensing
SPEED = 0.6             # m/s along the route
MAX_TURN = 0.8          # rad/s: at 2 Hz frames a turn moves at most 0.4 rad between frames
LOOKAHEAD = 0.6         # m, carrot distance of the route follower
STAGES = ("render", "noise", "backproject", "icp", "ekf")


# ------------------------------------------------------------------ route

def lanes(world_cfg) -> tuple[list[float], float, float]:
    """Lane y-positions (midway between shelf rows, plus one below the first row and one above
    the last) and the x of the west and east connectors."""
    s = world_cfg.shelves
    w, h = world_cfg.size
    rows = [s.y0 + i * s.spacing for i in range(s.rows)]
    if not rows:
        return [h / 2], 1.5, w - 1.5
    ys = [rows[0] - s.spacing / 2] + [y + s.spacing / 2 for y in rows]
    ys = [float(np.clip(y, 1.0, h - 1.0)) for y in ys]
    x_west = max(s.x0 - 1.0, 1.0)
    x_east = min((s.x1 + w) / 2, w - 0.8)
    return ys, x_west, x_east


def route_waypoints(world_cfg, start_xy) -> list[tuple[float, float]]:
    """The snake: start, then each lane end to end, alternating direction."""
    ys, xw, xe = lanes(world_cfg)
    pts = [tuple(start_xy)]
    for i, y in enumerate(ys):
        a, b = (xw, xe) if i % 2 == 0 else (xe, xw)
        pts += [(a, y), (b, y)]
    return pts


def _free_grid(layout, clearance: float, cell: float = 0.1):
    """OccupancyGrid of the true world: obstacles, targets and walls occupied, the rest free."""
    from testbed.coordination.grid import L_MAX, L_MIN, OccupancyGrid

    grid = OccupancyGrid(layout.size, cell)
    grid.logodds[1:-1, 1:-1] = L_MIN
    rects = list(layout.footprints)
    rects += [(x - 0.2, y - 0.2, x + 0.2, y + 0.2) for x, y, _ in layout.targets]
    centres = grid.centre(*np.indices((grid.nx, grid.ny)))
    for x0, y0, x1, y1 in rects:
        inside = ((centres[..., 0] >= x0) & (centres[..., 0] <= x1)
                  & (centres[..., 1] >= y0) & (centres[..., 1] <= y1))
        grid.logodds[inside] = L_MAX
    return grid, grid.inflated(clearance)


def plan_route(world_cfg, layout, start_xy, route_m: float, clearance: float = 0.45) -> np.ndarray:
    """Dense (N x 2) route of route_m metres: the snake, each leg planned around obstacles,
    driven back and forth as often as needed."""
    from testbed.coordination.planner import cell_costs, plan_from, simplify

    grid, _ = _free_grid(layout, clearance)
    cost = cell_costs(grid, clearance)
    wps = route_waypoints(world_cfg, start_xy)
    legs = []
    for a, b in zip(wps[:-1], wps[1:]):
        cm = plan_from(grid, a, cost)
        goal = cm.nearest_reachable(b, 1.0, closest_to_centre=True)
        if goal is None:
            raise RuntimeError(f"route waypoint ({b[0]:.1f}, {b[1]:.1f}) is not reachable")
        cells = cm.path_to(goal)
        cells[0] = a  # start exactly where the leg starts
        legs.append(cells)
    snake = np.concatenate(legs)
    path, out = snake, [snake]
    while _length(np.concatenate(out)) < route_m:  # too short: drive it back, and again
        path = path[::-1]
        out.append(path[1:])
    dense = simplify(np.concatenate(out), 0.2)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(dense, axis=0).T))])
    return dense[s <= route_m]


def _length(xy) -> float:
    return float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0


class RouteFollower:
    """Carrot follower on the true pose: aim at the first route point beyond the lookahead
    (the index only moves forward, so a snake never jumps lanes); turn in place when the
    heading error is large."""

    def __init__(self, path: np.ndarray):
        self.path, self.i = path, 0

    def control(self, pose) -> tuple[float, float, bool]:
        x, y, th = pose
        p, n = self.path, len(self.path)
        while self.i < n - 1 and math.hypot(p[self.i, 0] - x, p[self.i, 1] - y) < LOOKAHEAD:
            self.i += 1
        tx, ty = p[self.i]
        dist = math.hypot(tx - x, ty - y)
        if self.i == n - 1 and dist < 0.15:
            return 0.0, 0.0, True
        alpha = wrap_angle(math.atan2(ty - y, tx - x) - th)
        if abs(alpha) > 0.7:
            return 0.0, math.copysign(MAX_TURN, alpha), False
        v = SPEED * math.cos(alpha) * (min(1.0, dist / LOOKAHEAD) if self.i == n - 1 else 1.0)
        return v, float(np.clip(2.0 * alpha, -MAX_TURN, MAX_TURN)), False


# ------------------------------------------------------------------ one seed

def run_seed(cfg, route_m: float, threads: int = 1) -> dict:
    """Drive the route once in cfg's world with cfg.run.seed; trajectories, metrics, costs."""
    from testbed.sim.seeds import Seeds
    from testbed.estimation.ate import ate_rmse, consistency, drift_percent, path_length
    from testbed.estimation.icp import Localizer
    from testbed.robot.diffdrive import DiffDriveRobot
    from testbed.sensors.camera import RgbdCamera
    from testbed.sensors.camera_model import T_robot_camera, depth_to_points_robot
    from testbed.sensors.depth_noise import DepthNoise
    from testbed.sensors.proprioception import Proprioception
    from testbed.sim import layout as layout_mod
    from testbed.sim.world import SimWorld

    seeds = Seeds.split(cfg.run.seed, 1)
    layout = layout_mod.generate(cfg.world, 1, seeds.world)
    world = SimWorld(cfg.world, layout, cfg.rates.physics_hz,
                     solver_iterations=cfg.rates.physics_solver_iterations)
    try:
        start = layout.starts[0]
        robot = DiffDriveRobot(cfg.robot, world.client, start)
        cam_cfg = cfg.sensors.camera
        camera = RgbdCamera(cam_cfg, world.client)
        pose0 = np.array(robot.true_pose())
        motion = Proprioception(cfg, robot, seeds.robots[0], pose0)
        loc = Localizer(cfg.estimation.for_noise(cfg.noise.scale), pose0=tuple(pose0), threads=threads)
        noise = DepthNoise(cfg.sensors.depth_noise, camera.K, cfg.noise.scale, seeds.sensors,
                           min_range_m=cam_cfg.min_range_m, max_range_m=cam_cfg.max_range_m)
        T_rc = T_robot_camera(robot.cam_x, robot.cam_z)
        path = plan_route(cfg.world, layout, (start.x, start.y), route_m)
        follower = RouteFollower(path)

        icp_time = []  # time inside the ICP front end, to split camera_frame into ICP and EKF
        if loc.icp is not None:
            register = loc.icp.register

            def timed_register(*a, **k):
                t0 = time.perf_counter()
                try:
                    return register(*a, **k)
                finally:
                    icp_time.append(time.perf_counter() - t0)
            loc.icp.register = timed_register

        dt = 1.0 / cfg.rates.control_hz
        substeps = max(int(round(cfg.rates.physics_hz * dt)), 1)
        cam_period = 1.0 / cam_cfg.rate_hz
        max_ticks = int(3 * route_m / SPEED / dt) + 600
        track = {k: [pose0.copy()] for k in ("true", "odom", "dead_reckoning", "icp", "ekf")}
        covs = [loc.cov]
        cost = {k: [] for k in STAGES}
        t, next_cam, predict_s = 0.0, cam_period, 0.0
        for _ in range(max_ticks):
            v, w, done = follower.control(robot.true_pose())
            if done:
                break
            robot.command(v, w)
            for _ in range(substeps):
                robot.actuate(dt / substeps)
                world.step(1)
            t += dt
            st = motion.step(dt)
            t0 = time.perf_counter()
            loc.odom_tick(st.delta, st.cov, st.wheel_delta)
            predict_s += time.perf_counter() - t0
            if t + 1e-9 >= next_cam:
                next_cam += cam_period
                t0 = time.perf_counter()
                eye, R = robot.camera_eye()
                frame = camera.render(eye, R, t)
                t1 = time.perf_counter()
                clean = np.where(frame.seg == robot.body, np.nan, frame.depth)  # self-mask
                depth = noise.apply(clean)
                t2 = time.perf_counter()
                pts = depth_to_points_robot(depth, camera.K, T_rc, stride=ICP_STRIDE)
                t3 = time.perf_counter()
                n_icp = len(icp_time)
                loc.camera_frame(pts)
                t4 = time.perf_counter()
                icp_s = icp_time[-1] if len(icp_time) > n_icp else 0.0
                for k, s in zip(STAGES, (t1 - t0, t2 - t1, t3 - t2, icp_s,
                                         t4 - t3 - icp_s + predict_s)):
                    cost[k].append(s * 1e3)
                predict_s = 0.0
            track["true"].append(np.array(robot.true_pose()))
            track["odom"].append(loc.pose_odom.copy())
            track["dead_reckoning"].append(loc.pose_dead_reckoning.copy())
            track["icp"].append(loc.pose_icp.copy())
            track["ekf"].append(loc.pose_ekf.copy())
            covs.append(loc.cov)
    finally:
        world.close()

    track = {k: np.array(v) for k, v in track.items()}
    true = track["true"]
    dist = path_length(true)
    c = loc.counters
    res = {
        "seed": cfg.run.seed, "distance_m": dist, "sim_time_s": t, "route_done": bool(done),
        "frames": c.frames, "accepted": c.accepted, "degenerate": c.degenerate,
        "rejected_gate": c.rejected_gate, "rejected_odom": c.rejected_odom, "failed": c.failed,
    }
    for k in ("ekf", "odom", "dead_reckoning", "icp"):
        if k == "icp" and loc.icp is None:  # no ICP track to score
            res.update(ate_icp_m=float("nan"), drift_icp_pct=float("nan"),
                       max_err_icp_m=float("nan"))
            continue
        res[f"ate_{k}_m"] = ate_rmse(true, track[k])
        res[f"drift_{k}_pct"] = drift_percent(true, track[k], dist)
        res[f"max_err_{k}_m"] = float(np.max(np.hypot(*(true[:, :2] - track[k][:, :2]).T)))
    # the first sample is the known start (zero error, near-zero covariance): not scored
    res.update({f"ekf_{k}": v for k, v in consistency(true[1:], track["ekf"][1:], covs[1:]).items()})
    res["cost_ms"] = {k: float(np.median(v)) if v else float("nan") for k, v in cost.items()}
    res["cost_ms"]["icp+ekf"] = (float(np.median(np.add(cost["icp"], cost["ekf"])))
                                 if cost["icp"] else float("nan"))
    return {"metrics": res, "track": track, "layout": layout, "route": path, "cost": cost}


# ------------------------------------------------------------------ benchmark

def run_localize(world: str = "warehouse", seeds=(0, 1, 2, 3, 4), overrides=(), out_dir=None,
                 route_m: float = 120.0, threads: int = 1, echo=print) -> dict:
    """Run the route for each seed; per-seed and median metrics, stage costs; writes
    localize.json and localize_traj.png (first seed) to out_dir when given."""
    from testbed import config

    per_seed, costs, first = [], {k: [] for k in STAGES + ("icp+ekf",)}, None
    for seed in seeds:
        cfg = config.load(world, overrides=list(overrides), seed=int(seed), robots=1)
        r = run_seed(cfg, route_m, threads)
        per_seed.append(r["metrics"])
        for k in STAGES:
            costs[k] += r["cost"][k]
        costs["icp+ekf"] += list(np.add(r["cost"]["icp"], r["cost"]["ekf"]))
        first = first or r
        if echo:
            m = r["metrics"]
            echo(f"  seed {seed}: {m['distance_m']:.1f} m, ATE ekf {m['ate_ekf_m']:.3f} "
                 f"odom {m['ate_odom_m']:.3f} icp {m['ate_icp_m']:.3f} m")

    keys = [k for k in per_seed[0] if k.startswith(("ate_", "drift_", "max_err_", "ekf_"))] + ["distance_m"]
    median = {k: float(np.median([m[k] for m in per_seed])) for k in keys}
    ratios = _ratios(per_seed, "ate_odom_m")
    dr_ratios = _ratios(per_seed, "ate_dead_reckoning_m")
    summary = {
        "world": world, "seeds": list(map(int, seeds)), "overrides": list(overrides),
        "route_m": route_m, "per_seed": per_seed, "median": median,
        "ekf_over_odom": ratios, "ekf_over_odom_median": float(np.median(ratios)),
        "worst_ekf_over_odom": float(np.max(ratios)),
        "ekf_over_dead_reckoning": dr_ratios,
        "ekf_over_dead_reckoning_median": float(np.median(dr_ratios)),
        "worst_ekf_over_dead_reckoning": float(np.max(dr_ratios)),
        "cost_ms_median": {k: float(np.median(v)) if v else float("nan") for k, v in costs.items()},
        "frames": int(len(costs["render"])),
    }
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "localize.json").write_text(json.dumps(summary, indent=2))
        plot_tracks(first, out / "localize_traj.png", world)
        summary["files"] = [str(out / "localize.json"), str(out / "localize_traj.png")]
    if echo:
        echo(format_table(summary))
    return summary


def _ratios(per_seed, key) -> list[float]:
    """EKF ATE over another track's ATE, per seed."""
    return [m["ate_ekf_m"] / m[key] if m[key] > 0 else float("nan") for m in per_seed]


def format_table(summary: dict) -> str:
    lines = [f"{'seed':>6} {'dist m':>7} {'ATE ekf':>8} {'ATE odom':>9} {'ATE dr':>7} {'ATE icp':>8} "
             f"{'ekf/odom':>9} {'ekf/dr':>7} {'drift ekf%':>11} {'drift odom%':>12} {'drift icp%':>11} "
             f"{'in95 xy':>8} {'in95 th':>8} {'acc/frames':>11} {'degen':>6} {'gated':>6}"]

    def row(name, m, ratio, dr_ratio, extra=""):
        return (f"{name:>6} {m['distance_m']:7.1f} {m['ate_ekf_m']:8.3f} {m['ate_odom_m']:9.3f} "
                f"{m['ate_dead_reckoning_m']:7.3f} {m['ate_icp_m']:8.3f} {ratio:9.2f} {dr_ratio:7.2f} "
                f"{m['drift_ekf_pct']:11.2f} {m['drift_odom_pct']:12.2f} {m['drift_icp_pct']:11.2f} "
                f"{m['ekf_inside_95_pos']:8.2f} {m['ekf_inside_95_heading']:8.2f}{extra}")
    for m, ratio, dr_ratio in zip(summary["per_seed"], summary["ekf_over_odom"],
                                  summary["ekf_over_dead_reckoning"]):
        lines.append(row(str(m["seed"]), m, ratio, dr_ratio,
                         f" {m['accepted']:>5}/{m['frames']:<5} {m['degenerate']:6d} "
                         f"{m['rejected_gate']:6d}"))
    lines.append(row("median", summary["median"], summary["ekf_over_odom_median"],
                     summary["ekf_over_dead_reckoning_median"]))
    lines.append("odom: the wheel encoders alone; dr: dead reckoning, the wheels' distance with "
                 "the gyro's heading (what the EKF predicts with; the same as odom without a gyro)")
    lines.append("in95: share of samples where the EKF's error lies inside its own 95 % "
                 "covariance bound (position, heading); 0.95 is a consistent filter")
    c = summary["cost_ms_median"]
    lines.append(f"per-frame cost, median of {summary['frames']} frames [ms]: "
                 + ", ".join(f"{k} {c[k]:.2f}" for k in STAGES + ("icp+ekf",)))
    return "\n".join(lines)


def plot_tracks(r: dict, path: Path, world: str) -> None:
    from testbed.report.plots import draw_layout, plt

    layout, tr, m = r["layout"], r["track"], r["metrics"]
    w, h = layout.size
    fig, ax = plt.subplots(figsize=(11, 11 * h / w + 1))
    draw_layout(ax, layout)
    ax.plot(r["route"][:, 0], r["route"][:, 1], ":", color="0.6", lw=0.8, label="route")
    style = {"true": ("k", "-", "ground truth"), "odom": ("tab:red", "--", "wheel odometry"),
             "dead_reckoning": ("tab:purple", ":", "dead reckoning (wheels + gyro)"),
             "icp": ("tab:orange", "-.", "ICP"), "ekf": ("tab:blue", "-", "EKF")}
    for k, (col, ls, label) in style.items():
        ate = f" (ATE {m[f'ate_{k}_m']:.2f} m)" if k != "true" else ""
        ax.plot(tr[k][:, 0], tr[k][:, 1], ls, color=col, lw=1.1, label=label + ate)
    ax.set_title(f"{world} · seed {m['seed']} · {m['distance_m']:.0f} m · "
                 f"ICP frames accepted {m['accepted']}/{m['frames']}")
    ax.legend(loc="upper left", fontsize=8)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
