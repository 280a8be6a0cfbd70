"""Live recording of an episode into episode.rrd (`testbed run ... --record`).

The Recorder is the episode's observer: the episode calls it at a few points and it only
reads what it is handed (it never draws random numbers nor changes a robot), so a recorded
run's metrics are those of the same run unrecorded. Calls, in the order an episode makes them:
  on_world(layout, K)                        once, before the first step
  on_frame(i, step, t, eye, R, seen)         each camera frame of robot i (true camera pose)
  on_edges(i, prob, bev_mask, bev_cells)     semantic mode: the edge map and the BEV mask it sends
  on_step(step, t, agents, robots, radio, world)   after the step's decisions
and close() when the episode is over."""
from __future__ import annotations

from collections import Counter
from pathlib import Path

import cv2
import numpy as np

RRD_FILE = "episode.rrd"
JPEG_QUALITY = 90   # camera RGB: a fifth of the raw bytes, artefacts below the sensor noise
INSTALL_HINT = "--record needs the Rerun SDK: pip install 'testbed[viz]' (or rerun-sdk)"


def rerun_missing() -> bool:
    import importlib.util

    return importlib.util.find_spec("rerun") is None


def _confidence_colours(conf: np.ndarray) -> np.ndarray:
    """Anchors coloured by confidence: dark blue (low) to yellow (high), 0-255."""
    c = np.clip(np.asarray(conf, np.float32) / max(float(np.max(conf)), 1e-9), 0, 1)[:, None]
    low, high = np.array([40, 40, 160], np.float32), np.array([250, 230, 40], np.float32)
    return (low + c * (high - low)).astype(np.uint8)


class Recorder:
    def __init__(self, path: Path, cfg):
        import rerun

        from testbed.viz.rerun_log import RerunLog

        self.cfg = cfg
        self.log = RerunLog(Path(path), robot_radius=cfg.robot.radius)
        self.rr = rerun
        self._pinholes: set[int] = set()
        self._bits = Counter()       # the radio's cumulative counters at the last step
        self._outcomes = Counter()
        self._states: dict[int, str] = {}

    # ------------------------------------------------------------------ calls

    def on_world(self, layout, K) -> None:
        self.K = K
        self.log.at(0, 0.0)
        self.log.world(layout, self.cfg.world.models, self.cfg.world.wall_height)

    def on_frame(self, i: int, step: int, t: float, eye, R, seen) -> None:
        rr, rec = self.rr, self.log.rec
        self.log.at(step, t)
        cam = f"robot/{i}/camera"
        if i not in self._pinholes:
            self._pinholes.add(i)
            K = self.K
            rec.log(cam, rr.Pinhole(focal_length=[K.fx, K.fy], principal_point=[K.cx, K.cy],
                                    width=K.width, height=K.height, camera_xyz=rr.ViewCoordinates.FLU,
                                    image_plane_distance=0.5), static=True)
        rec.log(cam, rr.Transform3D(translation=np.asarray(eye, np.float32), mat3x3=np.asarray(R, np.float32)))
        rec.log(f"{cam}/rgb", rr.Image(seen.rgb).compress(jpeg_quality=JPEG_QUALITY))
        # millimetres in uint16, 0 invalid: half the bytes of float32, finer than any depth noise
        mm = np.clip(np.nan_to_num(seen.depth, nan=0.0) * 1000.0, 0, 65535).astype(np.uint16)
        rec.log(f"{cam}/depth", rr.DepthImage(mm, meter=1000.0))

    def on_edges(self, i: int, prob: np.ndarray, bev_mask: np.ndarray, bev_cells: np.ndarray) -> None:
        rr, rec = self.rr, self.log.rec
        rec.log(f"robot/{i}/camera/edges", rr.Image((np.clip(prob, 0, 1) * 255).astype(np.uint8), color_model="L"))
        # the mask's grid is [i along x, j along y]: transposed and flipped, north is up; as a
        # PNG, since the mostly empty grid is the largest image of a frame raw
        img = np.flipud(np.asarray(bev_mask, bool).T).astype(np.uint8) * 255
        png = cv2.imencode(".png", img)[1].tobytes()
        rec.log(f"robot/{i}/bev_mask", rr.EncodedImage(contents=png, media_type="image/png"))
        cells = np.asarray(bev_cells, np.float32).reshape(-1, 2)
        rec.log(f"robot/{i}/bev_edges", rr.Points3D(np.column_stack([cells, np.full(len(cells), 0.02, np.float32)]),
                                                    radii=0.03, colors=[(250, 250, 250)]))

    def on_step(self, step: int, t: float, agents, robots, radio, world) -> None:
        lg, rr = self.log, self.rr
        lg.at(step, t)
        lg.targets(world.target_positions(), world.target_labels)
        tables = {}
        for a, rb in zip(agents, robots):
            i = a.id
            tx, ty, tth = rb.true_pose()
            lg.pose(i, "true", tx, ty, tth)
            lg.pose(i, "est", a.pose[0], a.pose[1], a.pose[2])
            sd = np.sqrt(np.clip(np.diag(a.cov), 0.0, None))
            lg.cov(i, a.pose[0], a.pose[1], float(sd[0]), float(sd[1]))
            target = -1 if a.target is None else int(a.target)
            text = f"{a.state}:{target}"
            if self._states.get(i) != text:   # a state line when it changes
                self._states[i] = text
                lg.state(i, a.state, target, a.state == "carry")
            lg.events(i, a.events)
            tables.setdefault(id(a.know.objects), (i, a.know.objects))
            scene = a.know.scene
            if scene is not None:
                pts, conf = scene.anchors()
                if len(pts):
                    lg.rec.log(f"robot/{i}/scene/anchors", rr.Points3D(np.asarray(pts, np.float32), radii=0.03,
                                                                       colors=_confidence_colours(conf)))
        for i, objects in tables.values():   # oracle: one shared table
            ents = list(objects.entities.values())
            lg.objects(i, [e.id for e in ents], [e.label for e in ents], [e.x for e in ents],
                       [e.y for e in ents], [int(e.status) for e in ents])
        if radio is not None:
            self._comms(radio)

    def _comms(self, radio) -> None:
        bits = Counter(radio.bits_by_kind)
        bits["total"] = radio.bits_sent
        self.log.bits({k: bits[k] - self._bits[k] for k in bits})
        self._bits = bits
        log = radio.log
        outcomes = Counter(log.lost) + Counter({f"dropped:{k}": n for k, n in log.dropped.items()})
        outcomes["delivered"] = sum(log.latency.values())
        self.log.packets({k: outcomes[k] - self._outcomes[k] for k in outcomes})
        self._outcomes = outcomes

    def close(self) -> None:
        self.log.close()
