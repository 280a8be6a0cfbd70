"""A top-down video of a finished run (`testbed replay RUN_DIR --out FILE.mp4`), drawn with
OpenCV from its tables: the world, each robot's true path (solid) and estimated path (thin) so
far, true pose with heading, estimated pose (ring), targets (on the floor, claimed: a ring in the
claimer's colour and a line to it, carried: on the robot, delivered: in the depot), and a line
with step, simulated time and the delivered count.

Frames: one per step by default; with fps, that many per simulated second, poses interpolated
linearly between steps (the video then plays in real time)."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from testbed.sim.world import KIND_COLOURS, label_colour
from testbed.viz.colours import MODEL_COLOUR, robot_colour
from testbed.viz.run_tables import RunTables

WIDTH_PX = 960            # frame width; height follows the world's aspect
HEADER_PX = 36
STEP_FPS = 10             # playback rate of one-frame-per-step videos
FLOOR_BGR = (235, 235, 235)


def _bgr(rgb255) -> tuple[int, int, int]:
    return int(rgb255[2]), int(rgb255[1]), int(rgb255[0])


def _bgr01(c) -> tuple[int, int, int]:
    return _bgr([round(255 * v) for v in c[:3]])


class TopDown:
    """Draws frames of one run; world pixels: x right, y up."""

    def __init__(self, run: RunTables):
        self.run = run
        w, h = run.layout.size
        self.ppm = WIDTH_PX / (w + 1.0)
        self.size = (WIDTH_PX, int(round((h + 1.0) * self.ppm)) + HEADER_PX)
        self._h = h
        self.background = self._world()

    def px(self, x, y) -> tuple[int, int]:
        return (int(round((x + 0.5) * self.ppm)), int(round(HEADER_PX + (self._h + 0.5 - y) * self.ppm)))

    def _rect(self, img, r, colour, thickness=-1) -> None:
        x0, y0, x1, y1 = r
        cv2.rectangle(img, self.px(x0, y1), self.px(x1, y0), colour, thickness)

    def _world(self) -> np.ndarray:
        lay = self.run.layout
        img = np.full((self.size[1], self.size[0], 3), 255, np.uint8)
        w, h = lay.size
        self._rect(img, (0, 0, w, h), FLOOR_BGR)
        self._rect(img, lay.depot, (150, 225, 160))
        for b in lay.boxes:
            self._rect(img, (b.x - b.sx / 2, b.y - b.sy / 2, b.x + b.sx / 2, b.y + b.sy / 2),
                       _bgr01(KIND_COLOURS[b.kind]))
        for r in lay.footprints[len(lay.boxes):]:   # world.models (testbed/sim/layout.py)
            self._rect(img, r, _bgr(MODEL_COLOUR))
            x0, y0, x1, y1 = r
            cv2.line(img, self.px(x0, y0), self.px(x1, y1), (255, 255, 255), 1)
            cv2.line(img, self.px(x0, y1), self.px(x1, y0), (255, 255, 255), 1)
        self._rect(img, (0, 0, w, h), (0, 0, 0), 2)
        return img

    def frame(self, t: float, step: int, poses: dict, paths: dict, track, delivered: int) -> np.ndarray:
        """poses: robot -> (true x, y, yaw, est x, y, yaw); paths: robot -> (true Nx2, est Nx2)."""
        img = self.background.copy()
        r_px = max(int(round(self.run.cfg.robot.radius * self.ppm)), 3)
        for i, (tp, ep) in paths.items():
            c = _bgr(robot_colour(i))
            if len(ep) > 1:
                cv2.polylines(img, [np.array([self.px(*q) for q in ep], np.int32)], False,
                              tuple(v // 2 + 127 for v in c), 1, cv2.LINE_AA)
            if len(tp) > 1:
                cv2.polylines(img, [np.array([self.px(*q) for q in tp], np.int32)], False, c, 2, cv2.LINE_AA)
        half = max(int(round(self.run.cfg.world.targets.size / 2 * self.ppm)), 3)
        for k, (x, y) in enumerate(track.xy):
            if track.state[k] == "carried":
                continue   # drawn on its robot below
            cx, cy = self.px(x, y)
            cv2.rectangle(img, (cx - half, cy - half), (cx + half, cy + half), _bgr01(label_colour(track.labels[k])), -1)
            cv2.rectangle(img, (cx - half, cy - half), (cx + half, cy + half), (0, 0, 0), 1)
            r = track.claimer[k]
            if r >= 0 and r in poses:
                c = _bgr(robot_colour(r))
                cv2.circle(img, (cx, cy), half * 2 + 2, c, 2, cv2.LINE_AA)
                cv2.line(img, self.px(*poses[r][:2]), (cx, cy), c, 1, cv2.LINE_AA)
        for i, (x, y, yaw, xe, ye, yawe) in poses.items():
            c = _bgr(robot_colour(i))
            cen = self.px(x, y)
            cv2.circle(img, cen, r_px, c, -1, cv2.LINE_AA)
            tip = self.px(x + 1.6 * self.run.cfg.robot.radius * np.cos(yaw), y + 1.6 * self.run.cfg.robot.radius * np.sin(yaw))
            cv2.line(img, cen, tip, (0, 0, 0), 2, cv2.LINE_AA)
            est = self.px(xe, ye)
            cv2.circle(img, est, r_px, c, 1, cv2.LINE_AA)
            etip = self.px(xe + 1.3 * self.run.cfg.robot.radius * np.cos(yawe), ye + 1.3 * self.run.cfg.robot.radius * np.sin(yawe))
            cv2.line(img, est, etip, c, 1, cv2.LINE_AA)
            cv2.putText(img, str(i), (cen[0] + r_px, cen[1] - r_px), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1,
                        cv2.LINE_AA)
        for k, s in enumerate(track.state):
            if s == "carried" and track.holder[k] in poses:
                cx, cy = self.px(*poses[track.holder[k]][:2])
                cv2.rectangle(img, (cx - half, cy - half), (cx + half, cy + half), _bgr01(label_colour(track.labels[k])), -1)
                cv2.rectangle(img, (cx - half, cy - half), (cx + half, cy + half), (255, 255, 255), 1)
        m = self.run.cfg
        text = f"{m.world.name} | {m.run.mode} | step {step}   t {t:6.1f} s   delivered {delivered}/{len(track.labels)}"
        cv2.putText(img, text, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
        return img


def _pose_table(run: RunTables):
    """robot -> arrays over steps: t, true x y yaw, est x y yaw (yaws unwrapped)."""
    tr = run.trace
    out = {}
    for r in run.robots:
        sel = np.flatnonzero(tr["robot"] == r)
        sel = sel[np.argsort(tr["step"][sel], kind="stable")]
        cols = [tr[c][sel].astype(float) for c in ("x_true", "y_true", "yaw_true", "x_est", "y_est", "yaw_est")]
        cols[2], cols[5] = np.unwrap(cols[2]), np.unwrap(cols[5])
        out[r] = (tr["step"][sel], tr["t"][sel].astype(float), np.column_stack(cols))
    return out


def frames(run: RunTables, fps: float | None = None, last_step: int | None = None):
    """Yields (step, image): one per step, or fps per simulated second."""
    draw, track, table = TopDown(run), run.target_track(), _pose_table(run)
    tr = run.trace
    steps = [int(s) for s in run.steps if last_step is None or s <= last_step]
    t_of = {int(s): float(t) for s, t in zip(tr["step"], tr["t"])}
    starts = {i: (p.x, p.y) for i, p in enumerate(run.layout.starts)}
    for n, step in enumerate(steps):
        track.advance(step)
        delivered = max(int(tr["delivered"][k]) for k in run.robot_rows(step).values())
        t1 = t_of[step]
        t0 = t_of[steps[n - 1]] if n else 0.0
        times = [t1] if not fps else list(np.arange(t0 + 1.0 / fps, t1 + 1e-9, 1.0 / fps)) or [t1]
        for t in times:
            poses, paths = {}, {}
            for i, (st, ts, v) in table.items():
                upto = st <= step
                ts_i, v_i = ts[upto], v[upto]
                start = starts.get(i, tuple(v_i[0, :2]))
                t_all = np.concatenate([[0.0], ts_i])
                v_all = np.vstack([[*start, v_i[0, 2], *start, v_i[0, 5]], v_i])
                now = np.array([np.interp(t, t_all, v_all[:, c]) for c in range(6)])
                poses[i] = tuple(now)
                keep = t_all < t
                tp = np.vstack([v_all[keep][:, :2], now[None, :2]])
                ep = np.vstack([v_all[keep][:, 3:5], now[None, 3:5]])
                paths[i] = (tp, ep)
            yield step, draw.frame(t, step, poses, paths, track, delivered)


def write_video(run: RunTables, path: Path, fps: float | None = None) -> int:
    """Writes the mp4 (MPEG-4 part 2, OpenCV's mp4v); returns the frames written."""
    draw = TopDown(run)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps or STEP_FPS), draw.size)
    if not writer.isOpened():
        raise OSError(f"OpenCV cannot write {path}")
    n = 0
    try:
        for _, img in frames(run, fps):
            writer.write(img)
            n += 1
    finally:
        writer.release()
    return n


def write_frame(run: RunTables, path: Path, step: int | None = None) -> int:
    """One frame (the given step's, default the last) as a PNG; returns the step drawn."""
    last = int(run.steps[-1]) if step is None else int(step)
    img, drawn = None, last
    for drawn, img in frames(run, None, last_step=last):
        pass
    cv2.imwrite(str(path), img)
    return drawn
