"""What an episode looks like in Rerun: the world, the robots' poses, states and object tables,
the team's messages. One place for entity paths and colours, used by the live recorder
(record.py) and by the replay of a finished run's tables (replay.py).

Timelines: `step` (the decision step, a sequence) and `sim_time` (simulated seconds).
Entity paths:
  world/floor, world/walls, world/obstacles, world/models, world/depot, world/targets
  robot/<i>/true, robot/<i>/est        base pose (a transform; body and heading below it)
  robot/<i>/cov                        the filter's 2-sigma box around the estimate
  robot/<i>/state, robot/<i>/events    text: state and target; the robot's events
  robot/<i>/objects                    its object table (points, status colours, labels)
  robot/<i>/camera[/rgb|depth|edges]   live only: pinhole at the true camera pose and images
  robot/<i>/scene/anchors, robot/<i>/bev_edges, robot/<i>/bev_mask   live only
  comms/bits/<section or kind>, comms/packets/<outcome>, comms/events
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

from testbed.sim.world import KIND_COLOURS, label_colour
from testbed.types import Status
from testbed.viz.colours import MODEL_COLOUR, STATUS_COLOURS, robot_colour

MODEL_HEIGHT_M = 1.0   # a model's drawn height: layout.json keeps its footprint, not its mesh


def _rgb255(c) -> tuple[int, int, int]:
    return tuple(int(round(255 * v)) for v in c[:3])


class RerunLog:
    """An .rrd file being written; every log call lands at the time last set with at()."""

    def __init__(self, path: Path, robot_radius: float = 0.3):
        self.rec = rr.RecordingStream("testbed")
        self.rec.set_log_time_enabled(False)   # the timelines are the episode's: step and sim_time
        self.rec.save(str(path))
        self.radius = robot_radius
        self._drawn: set[tuple[int, str]] = set()   # robot bodies already logged (static)

    def at(self, step: int, t: float) -> None:
        self.rec.set_time("step", sequence=int(step))
        self.rec.set_time("sim_time", duration=float(t))

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()

    # ------------------------------------------------------------------ world (static)

    def world(self, layout, models=(), wall_height: float = 2.0) -> None:
        log = self.rec.log
        w, h = layout.size
        log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        log("world/floor", rr.Boxes3D(centers=[[w / 2, h / 2, -0.01]], half_sizes=[[w / 2, h / 2, 0.01]],
                                      colors=[(105, 105, 115)], fill_mode="solid"), static=True)
        t = 0.1
        walls = [((w / 2, -t / 2), (w / 2 + t, t / 2)), ((w / 2, h + t / 2), (w / 2 + t, t / 2)),
                 ((-t / 2, h / 2), (t / 2, h / 2)), ((w + t / 2, h / 2), (t / 2, h / 2))]
        log("world/walls", rr.Boxes3D(centers=[[cx, cy, wall_height / 2] for (cx, cy), _ in walls],
                                      half_sizes=[[hx, hy, wall_height / 2] for _, (hx, hy) in walls],
                                      colors=[_rgb255(KIND_COLOURS["wall"])]), static=True)
        if layout.boxes:
            b = layout.boxes
            log("world/obstacles", rr.Boxes3D(
                centers=[[o.x, o.y, o.height / 2] for o in b],
                half_sizes=[[o.sx / 2, o.sy / 2, o.height / 2] for o in b],
                colors=[_rgb255(KIND_COLOURS[o.kind]) for o in b], labels=[o.kind for o in b],
                fill_mode="solid"), static=True)
        if models:
            log("world/models", rr.Boxes3D(
                centers=[[m.x, m.y, MODEL_HEIGHT_M / 2] for m in models],
                half_sizes=[[m.footprint[0] / 2, m.footprint[1] / 2, MODEL_HEIGHT_M / 2] for m in models],
                rotation_axis_angles=[rr.RotationAxisAngle(axis=[0, 0, 1], radians=m.yaw) for m in models],
                colors=[MODEL_COLOUR], labels=[Path(m.path).stem for m in models]), static=True)
        x0, y0, x1, y1 = layout.depot
        log("world/depot", rr.Boxes3D(centers=[[(x0 + x1) / 2, (y0 + y1) / 2, 0.005]],
                                      half_sizes=[[(x1 - x0) / 2, (y1 - y0) / 2, 0.005]],
                                      colors=[(50, 200, 80)], labels=["depot"], fill_mode="solid"), static=True)
        if layout.targets:
            self.targets([(x, y, 0.125) for x, y, _ in layout.targets], [lb for _, _, lb in layout.targets],
                         static=True)

    def targets(self, xyz, labels, static: bool = False) -> None:
        """The true targets where they are (the world's, not any robot's belief)."""
        self.rec.log("world/targets", rr.Boxes3D(
            centers=np.asarray(xyz, dtype=np.float32), half_sizes=[[0.125, 0.125, 0.125]],
            colors=[_rgb255(label_colour(lb)) for lb in labels], labels=list(labels), fill_mode="solid"),
            static=static)

    # ------------------------------------------------------------------ robots

    def pose(self, i: int, which: str, x: float, y: float, yaw: float) -> None:
        """which: "true" or "est"; the base pose as a transform with the robot drawn under it."""
        path = f"robot/{i}/{which}"
        if (i, which) not in self._drawn:
            self._drawn.add((i, which))
            c = robot_colour(i) if which == "true" else tuple(v // 2 + 100 for v in robot_colour(i))
            r = self.radius
            self.rec.log(f"{path}/body", rr.Boxes3D(half_sizes=[[r, r * 0.8, 0.1]], centers=[[0, 0, 0.1]],
                                                     colors=[c], labels=[f"{i} {which}"]), static=True)
            self.rec.log(f"{path}/heading", rr.Arrows3D(origins=[[0, 0, 0.22]], vectors=[[2 * r, 0, 0]],
                                                         colors=[c]), static=True)
        self.rec.log(path, rr.Transform3D(translation=[x, y, 0.0],
                                          rotation=rr.RotationAxisAngle(axis=[0, 0, 1], radians=yaw)))

    def cov(self, i: int, x: float, y: float, sd_x: float, sd_y: float) -> None:
        self.rec.log(f"robot/{i}/cov", rr.Boxes3D(centers=[[x, y, 0.02]],
                                                  half_sizes=[[2 * sd_x + 1e-3, 2 * sd_y + 1e-3, 0.01]],
                                                  colors=[robot_colour(i)]))

    def state(self, i: int, state: str, target: int, carrying: bool) -> None:
        load = ", carrying" if carrying else ""
        goal = f" target {target}" if target >= 0 else ""
        self.rec.log(f"robot/{i}/state", rr.TextLog(f"{state}{goal}{load}", level="INFO"))

    def events(self, i: int, events) -> None:
        """A robot's events of this step; claims, releases, pickups and deliveries (the status
        changes the team hears of) also go to comms/events."""
        for e in events:
            self.rec.log(f"robot/{i}/events", rr.TextLog(e, level="INFO"))
            if e.split(":")[0] in ("claim", "release", "lapse", "pickup", "deliver", "abandon", "killed"):
                self.rec.log("comms/events", rr.TextLog(f"robot {i} {e}", level="INFO"))

    def objects(self, i: int, ids, labels, x, y, status) -> None:
        """Robot i's object table (its own estimated frame)."""
        x, y = np.asarray(x, np.float32), np.asarray(y, np.float32)
        pts = np.stack([x, y, np.full_like(x, 0.3)], axis=1) if len(x) else np.zeros((0, 3), np.float32)
        names = [Status(int(s)).name.lower() for s in status]
        self.rec.log(f"robot/{i}/objects", rr.Points3D(
            pts, radii=0.12, colors=[STATUS_COLOURS[int(s)] for s in status],
            labels=[f"{e} {lb} {n}" for e, lb, n in zip(ids, labels, names)]))

    # ------------------------------------------------------------------ comms

    def bits(self, by_kind: dict) -> None:
        for kind, bits in by_kind.items():
            self.rec.log(f"comms/bits/{kind}", rr.Scalars(float(bits)))

    def packets(self, by_outcome: dict) -> None:
        """Packet copies (or dropped messages) of this step by outcome, with a log line when any
        were lost or dropped."""
        totals: dict[str, float] = {}
        for outcome, n in by_outcome.items():   # lost:loss and lost:burst are both lost
            totals[outcome.split(":")[0]] = totals.get(outcome.split(":")[0], 0.0) + n
        for outcome, n in totals.items():
            self.rec.log(f"comms/packets/{outcome}", rr.Scalars(float(n)))
        bad = {k: n for k, n in by_outcome.items() if n and not k.startswith("delivered")}
        if bad:
            self.rec.log("comms/packets/log", rr.TextLog(", ".join(f"{k} {n}" for k, n in sorted(bad.items())),
                                                         level="WARN"))
