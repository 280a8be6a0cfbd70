"""`testbed bench`: a fixed scenario timed stage by stage. Prints, per stage, the median time
of one call and its share of the loop, the real-time factor, peak memory, and the whole
pipeline's time per robot camera frame as a multiple of rendering that frame."""
from __future__ import annotations

import math
import os
import resource
import sys
import time

import numpy as np

from testbed import config

EDGE_BENCH_SIZE = 256   # edge inference is timed per 256 x 256 image, a common benchmark size


def run_bench(world: str = "warehouse", robots: int = 6, mode: str = "semantic", perception: str = "realistic",
              steps: int = 60, seed: int = 0, overrides=()) -> dict:
    from testbed.sim.quiet import quiet_stdout

    with quiet_stdout():  # pybullet prints its build time on import
        from testbed.episode import Episode
    cfg = config.load(world, overrides=[f"perception.mode={perception}", "run.profile=true", *overrides],
                      mode=mode, robots=robots, seed=seed, max_steps=steps)
    with quiet_stdout():
        ep = Episode(cfg)
    t0 = time.perf_counter()
    result = ep.run()
    wall = time.perf_counter() - t0
    prof = result.metrics["profile"]
    frames = prof.get("render", {}).get("calls", 0)
    render = prof.get("render", {}).get("median_ms", float("nan"))
    loop_s = sum(s["total_s"] for s in prof.values())
    per_frame_ms = 1e3 * wall / frames if frames else float("nan")
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {
        "scenario": {"world": world, "robots": robots, "mode": mode, "perception": perception, "steps": steps,
                     "seed": seed, "camera_hz": cfg.sensors.camera.rate_hz,
                     "camera": f"{cfg.sensors.camera.width}x{cfg.sensors.camera.height}"},
        "stages": prof,
        "sim_time_s": result.metrics["sim_time_s"],
        "wall_s": wall,
        "instrumented_s": loop_s,
        "real_time_factor": result.metrics["sim_time_s"] / wall,
        "robot_camera_frames": frames,
        "pipeline_ms_per_frame": per_frame_ms,
        "render_ms_per_frame": render,
        "pipeline_to_render": per_frame_ms / render if frames else float("nan"),
        "peak_memory_mib": peak_kb / 1024 if sys.platform != "darwin" else peak_kb / 2 ** 20,
    }


def format_bench(r: dict) -> str:
    s = r["scenario"]
    lines = [f"scenario: {s['world']}, {s['robots']} robots, {s['mode']}, {s['perception']} perception, "
             f"{s['steps']} steps, camera {s['camera']} at {s['camera_hz']} Hz, seed {s['seed']}",
             f"{'stage':<14}{'calls':>8}{'median ms':>12}{'share':>8}"]
    for name, st in r["stages"].items():
        lines.append(f"{name:<14}{st['calls']:>8}{st['median_ms']:>12.2f}{100 * st['share']:>7.1f}%")
    lines += [f"real-time factor      {r['real_time_factor']:.2f}  ({r['sim_time_s']:.0f} s simulated in "
              f"{r['wall_s']:.1f} s)",
              f"pipeline per frame    {r['pipeline_ms_per_frame']:.1f} ms = {r['pipeline_to_render']:.2f} x render "
              f"({r['render_ms_per_frame']:.1f} ms), over {r['robot_camera_frames']} robot camera frames",
              f"peak memory           {r['peak_memory_mib']:.0f} MiB"]
    return "\n".join(lines)


# ---------------------------------------------------------------- testbed bench --robots 2,4,6

def _bench_in_child(kwargs: dict) -> dict:
    return run_bench(**kwargs)


def run_scaling(world: str = "warehouse", counts=(2, 4, 6, 8, 12), mode: str = "semantic",
                perception: str = "realistic", steps: int = 60, seed: int = 0, overrides=()) -> dict:
    """run_bench for each team size, each in a fresh process (so that its peak memory is its
    own), and per stage its milliseconds per robot camera frame: the cost that grows with the
    team, which per-call medians hide when a stage runs once per step for everyone."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    runs = []
    for n in counts:
        kwargs = dict(world=world, robots=n, mode=mode, perception=perception, steps=steps, seed=seed,
                      overrides=tuple(overrides))
        with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context(method)) as pool:
            r = pool.submit(_bench_in_child, kwargs).result()
        frames = r["robot_camera_frames"]
        r["ms_per_robot_frame"] = {name: 1e3 * st["total_s"] / frames if frames else float("nan")
                                   for name, st in r["stages"].items()}
        runs.append(r)
    return {"scenario": {"world": world, "robots": list(counts), "mode": mode, "perception": perception,
                         "steps": steps, "seed": seed, "cpus": os.cpu_count(),
                         "load_average": os.getloadavg()[0]},
            "runs": runs}


def format_scaling(r: dict) -> str:
    s, runs = r["scenario"], r["runs"]
    stages = list(dict.fromkeys(name for run in runs for name in run["ms_per_robot_frame"]))
    width = 22

    def row(label, values, fmt):
        return f"{label:<{width}}" + "".join(f"{fmt(v):>9}" for v in values)

    lines = [f"scaling: {s['world']}, {s['mode']}, {s['perception']} perception, {s['steps']} steps, seed {s['seed']}, "
             f"{s['cpus']} CPUs (load average {s['load_average']:.1f} at the end)",
             row("robots", [run["scenario"]["robots"] for run in runs], str),
             row("real-time factor", [run["real_time_factor"] for run in runs], lambda v: f"{v:.2f}"),
             row("wall s", [run["wall_s"] for run in runs], lambda v: f"{v:.1f}"),
             row("robot camera frames", [run["robot_camera_frames"] for run in runs], str),
             row("peak memory MiB", [run["peak_memory_mib"] for run in runs], lambda v: f"{v:.0f}"),
             "ms per robot camera frame:"]
    for name in stages:
        lines.append(row(f"  {name}", [run["ms_per_robot_frame"].get(name, 0.0) for run in runs],
                         lambda v: f"{v:.2f}"))
    lines.append(row("  all stages", [sum(run["ms_per_robot_frame"].values()) for run in runs],
                     lambda v: f"{v:.2f}"))
    lines.append(row("  whole loop", [run["pipeline_ms_per_frame"] for run in runs], lambda v: f"{v:.2f}"))
    return "\n".join(lines)


# ---------------------------------------------------------------- testbed bench perception

def _free_pose(rng, layout, taken: list, targets) -> tuple[float, float, float]:
    """A point 0.5 m clear of every footprint and 0.7 m of the robots already placed, facing
    a random target (give or take 30 degrees), so that most views hold something to detect."""
    from testbed.sim.layout import rect_distance

    w, h = layout.size
    for _ in range(1000):
        x, y = rng.uniform(0.5, w - 0.5), rng.uniform(0.5, h - 0.5)
        if (all(rect_distance(x, y, r) >= 0.5 for r in layout.footprints)
                and all(math.hypot(x - a, y - b) >= 0.7 for a, b, _ in taken + list(targets))):
            tx, ty, _ = targets[rng.integers(len(targets))] if len(targets) else (x + 1.0, y, None)
            return x, y, math.atan2(ty - y, tx - x) + rng.uniform(-0.5, 0.5)
    raise RuntimeError("no free pose found for the perception benchmark")


def _place(robot, pose) -> None:
    import pybullet as p

    pos, _ = p.getBasePositionAndOrientation(robot.body, physicsClientId=robot.client)
    p.resetBasePositionAndOrientation(robot.body, [pose[0], pose[1], pos[2]],
                                      p.getQuaternionFromEuler([0, 0, pose[2]]), physicsClientId=robot.client)


def _stats(ms: list[float]) -> dict:
    return {"median_ms": float(np.median(ms)), "min_ms": float(np.min(ms)), "max_ms": float(np.max(ms)),
            "samples": len(ms)}


def run_perception_bench(world: str = "warehouse", robots: int = 6, poses: int = 4, repeats: int = 5,
                         seed: int = 0, edge_size: int = EDGE_BENCH_SIZE, overrides=()) -> dict:
    """Per-image cost of render, edges (at edge_size x edge_size and at the camera's resolution),
    anchors and detection, on real renders of `world` with its `robots` robots placed at
    `poses` sets of random free poses. Each stage is timed one image per call ("single") and
    once for all robots' images of a pose set ("batched", per image): edges run as one torch
    batch, the other stages have no batched form, so theirs is the loop over the robots.
    Every figure is over repeats x poses (x robots, single) timings, after one warm-up call.
    Torch uses run.threads threads (EdgeDetector splits a batch across them); the CLI sets
    it to every core unless told otherwise, while an episode keeps 1 unless set, since
    sweeps run one episode per core. The 1-minute load average at start and end is recorded: the cores may be shared."""
    import cv2

    from testbed.sim.quiet import quiet_stdout

    with quiet_stdout():
        from testbed.episode import Episode
        from testbed.perception.pidinet import EdgeDetector, native_bfloat16
    cfg = config.load(world, overrides=["perception.mode=realistic", *overrides], mode="semantic",
                      robots=robots, seed=seed)
    load_start = os.getloadavg()[0]
    with quiet_stdout():
        ep = Episode(cfg)
    try:
        K, size = ep.camera.K, cfg.world.targets.size
        pc = cfg.perception
        edges = EdgeDetector(pc.edge_model, threads=cfg.run.threads, precision=pc.edge_precision,
                             backend=pc.edge_backend)
        # the other CPU backend too (float32), so that a user sees what OpenVINO saves
        from testbed.perception.pidinet_openvino import openvino_available

        backend_other = ("torch" if edges.backend == "openvino" else
                         "openvino" if edges.precision == "float32" and openvino_available() else None)
        edges_backend_other = (EdgeDetector(pc.edge_model, threads=cfg.run.threads, precision="float32",
                                            backend=backend_other) if backend_other else None)
        # the other precision too, at the checked size, so a user sees what the choice costs
        other = "float32" if edges.precision == "bfloat16" else ("bfloat16" if native_bfloat16() else None)
        edges_other = (EdgeDetector(pc.edge_model, threads=cfg.run.threads, precision=other, backend="torch")
                       if other else None)
        rng = np.random.default_rng(seed)
        sets = []   # per pose set: the robot poses and, per robot, what its camera frame gives
        for _ in range(poses):
            placed = []
            for rb in ep.robots:
                placed.append(_free_pose(rng, ep.layout, placed, ep.layout.targets))
                _place(rb, placed[-1])
            views = []
            for rb, sense, pose in zip(ep.robots, ep.sensing, placed):
                eye, R = rb.camera_eye()
                f = ep.camera.render(eye, R, 0.0)
                depth = sense.depth_noise.apply(np.where(f.seg == rb.body, np.nan, f.depth))
                rgb = sense.rgb_noise.apply(f.rgb)
                views.append({"robot": rb, "eye": eye, "R": R, "pose": pose, "rgb": rgb, "depth": depth,
                              "rgb_edge": cv2.resize(rgb, (edge_size, edge_size), interpolation=cv2.INTER_LINEAR)})
            sets.append((placed, views))

        def render(v):
            ep.camera.render(v["eye"], v["R"], 0.0)

        def anchors(v):
            ep.anchors.extract(v["depth"], K, v["pose"], v["robot"].cam_x, v["robot"].cam_z,
                               stride=ep.cfg.perception.anchor_stride)

        def detect(v):
            ep.detector.detect(v["rgb"], v["depth"], K, v["pose"], v["robot"].cam_x, v["robot"].cam_z,
                               target_size=size)

        def loop(fn):
            return lambda vs: [fn(v) for v in vs]

        stages = {   # name: (one image, all robots' images)
            "render": (render, loop(render)),
            f"edges {edge_size}x{edge_size}": (lambda v: edges.predict(v["rgb_edge"][None]),
                                               lambda vs: edges.predict(np.stack([v["rgb_edge"] for v in vs]))),
            f"edges {K.width}x{K.height}": (lambda v: edges.predict(v["rgb"][None]),
                                            lambda vs: edges.predict(np.stack([v["rgb"] for v in vs]))),
        }
        if edges_backend_other is not None:
            stages[f"edges {edge_size}x{edge_size} {backend_other}"] = (
                lambda v: edges_backend_other.predict(v["rgb_edge"][None]),
                lambda vs: edges_backend_other.predict(np.stack([v["rgb_edge"] for v in vs])))
            stages[f"edges {K.width}x{K.height} {backend_other}"] = (
                lambda v: edges_backend_other.predict(v["rgb"][None]),
                lambda vs: edges_backend_other.predict(np.stack([v["rgb"] for v in vs])))
        if edges_other is not None:
            stages[f"edges {edge_size}x{edge_size} {other}"] = (
                lambda v: edges_other.predict(v["rgb_edge"][None]),
                lambda vs: edges_other.predict(np.stack([v["rgb_edge"] for v in vs])))
        stages |= {
            "anchors": (anchors, loop(anchors)),
            "detection": (detect, loop(detect)),
        }
        times = {name: {"single": [], "batched": []} for name in stages}
        for name, (one, _all) in stages.items():   # warm-up (torch's first call is slow)
            one(sets[0][1][0])
        for _ in range(repeats):
            for placed, views in sets:
                for rb, pose in zip(ep.robots, placed):
                    _place(rb, pose)
                for name, (one, batch) in stages.items():
                    for v in views:
                        t0 = time.perf_counter()
                        one(v)
                        times[name]["single"].append(1e3 * (time.perf_counter() - t0))
                    t0 = time.perf_counter()
                    batch(views)
                    times[name]["batched"].append(1e3 * (time.perf_counter() - t0) / len(views))
    finally:
        ep.world.close()
    return {
        "scenario": {"world": world, "robots": robots, "poses": poses, "repeats": repeats, "seed": seed,
                     "camera": f"{K.width}x{K.height}", "edge_input": f"{edge_size}x{edge_size}",
                     "edge_model": cfg.perception.edge_model, "edge_precision": edges.precision,
                     "edge_precision_other": other, "edge_backend": edges.backend,
                     "edge_device": str(edges.device),
                     "edge_backend_other": backend_other, "torch_threads": cfg.run.threads,
                     "load_average": [load_start, os.getloadavg()[0]], "cpus": os.cpu_count()},
        "stages": {name: {k: _stats(v) for k, v in t.items()} for name, t in times.items()},
    }


def format_perception_bench(r: dict) -> str:
    s = r["scenario"]
    n = s["robots"]

    def cell(st):
        return f"{st['median_ms']:>10.2f}  ({st['min_ms']:.1f}-{st['max_ms']:.1f})".ljust(26)

    lines = [f"perception cost per image: {s['world']}, {n} robots x {s['poses']} pose sets, {s['repeats']} repeats, "
             f"camera {s['camera']}, PiDiNet {s['edge_model']} (converted, {s['edge_precision']}, "
             f"{s.get('edge_backend', 'torch')} on {s.get('edge_device', 'cpu')}), "
             f"torch threads {s['torch_threads']}",
             f"load average {s['load_average'][0]:.1f} at start, {s['load_average'][1]:.1f} at end, "
             f"on {s['cpus']} CPUs (other processes slow every figure)",
             f"{'stage':<24}{'single: median ms (min-max)':<28}batched x{n}: median ms per image (min-max)"]
    for name, st in r["stages"].items():
        lines.append(f"{name:<24}{cell(st['single'])}  {cell(st['batched'])}".rstrip())
    edge = r["stages"][f"edges {s['edge_input']}"]["batched"]["median_ms"]
    line = (f"edges at {s['edge_input']}, batched x{n}: {edge:.1f} ms per image in {s['edge_precision']}")
    other = s.get("edge_precision_other")
    if other:
        edge_other = r["stages"][f"edges {s['edge_input']} {other}"]["batched"]["median_ms"]
        line += f", {edge_other:.1f} ms in {other}"
    backend_other = s.get("edge_backend_other")
    if backend_other:
        cam = f"edges {s['camera']}"
        line += (f"; at {s['camera']}: {r['stages'][cam]['batched']['median_ms']:.1f} ms through {s['edge_backend']}, "
                 f"{r['stages'][f'{cam} {backend_other}']['batched']['median_ms']:.1f} ms through {backend_other}")
    lines.append(line + f" (target 20 ms) beside render {r['stages']['render']['single']['median_ms']:.1f} ms")
    return "\n".join(lines)
