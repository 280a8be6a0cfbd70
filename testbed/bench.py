"""`testbed bench`: a fixed scenario timed stage by stage. Prints, per stage, the median time
of one call and its share of the loop, the real-time factor, peak memory, and the whole
pipeline's time per robot camera frame as a multiple of rendering that frame."""
from __future__ import annotations

import resource
import sys
import time

from testbed import config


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
