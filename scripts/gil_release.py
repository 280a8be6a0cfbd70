"""Which of a camera frame's native calls let another Python thread run while they work.

A thread that only loops and reads the clock runs beside each call in turn (a render, a
KISS-ICP registration, a batch of edges; the physics steps are left out: each needs the one
before it, so they could not overlap anything anyway). If the call holds the GIL, the
thread stops for the whole call: its longest pause is about the call's length. If the call
releases the GIL, the thread keeps going and its pauses stay short. What releases the GIL can
overlap with the episode's own thread (testbed/perception/edge_frontends.py does so for edges).

    OMP_NUM_THREADS=1 python scripts/gil_release.py
"""
from __future__ import annotations

import sys
import threading
import time

import numpy as np

from testbed import config
from testbed.sensors.camera_model import depth_to_points_robot
from testbed.sim.quiet import quiet_stdout

REPEATS = 20


def longest_pauses(call, repeats: int = REPEATS) -> tuple[float, float]:
    """(median ms of one call, the looping thread's longest pause in ms) over `repeats` calls."""
    stop, pauses = threading.Event(), []

    def loop():
        last = time.perf_counter()
        while not stop.is_set():
            now = time.perf_counter()
            pauses.append(now - last)
            last = now

    thread = threading.Thread(target=loop)
    thread.start()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    stop.set()
    thread.join()
    return 1e3 * float(np.median(times)), 1e3 * max(pauses)


def main() -> int:
    sys.setswitchinterval(0.0005)   # the looping thread gets the GIL back within half a millisecond
    with quiet_stdout():
        from testbed.episode import Episode

        cfg = config.load("warehouse", overrides=["perception.mode=realistic"], mode="semantic", robots=6,
                          seed=0, max_steps=1)
        ep = Episode(cfg)
    robot, sensing = ep.robots[0], ep.sensing[0]
    eye, R = robot.camera_eye()
    frame = ep.camera.render(eye, R, 0.0)
    points = depth_to_points_robot(frame.depth, sensing.K, sensing.T_robot_cam, stride=2)
    sensing.loc.camera_frame(points)   # a first frame, so that the next ones register
    batch = np.stack([frame.rgb] * len(ep.robots))
    calls = {"render (pybullet)": lambda: ep.camera.render(eye, R, 0.0),
             "registration (KISS-ICP)": lambda: sensing.loc.camera_frame(points),
             f"edges, batch of {len(batch)} ({ep.edge_front_end.net.backend})":
                 lambda: ep.edge_front_end.net.predict(batch)}
    print(f"{'call':<34}{'median ms':>10}{'longest pause ms':>18}  GIL")
    for name, call in calls.items():
        ms, pause = longest_pauses(call)
        print(f"{name:<34}{ms:>10.2f}{pause:>18.2f}  {'held' if pause >= 0.8 * ms else 'released'}")
    ep.world.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
