"""Recording and replaying episodes: layout.json, episode.rrd read back with Rerun's own reader
and CLI, the top-down video read back with OpenCV, and recording changing no metric."""
import importlib.util
import json
import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from conftest import what_it_computed

needs_rerun = pytest.mark.skipif(importlib.util.find_spec("rerun") is None,
                                 reason="the Rerun SDK (pip install '.[viz]') is not installed")

STEPS = 8
RUN_ARGS = ["small", "--mode", "semantic", "--robots", "2", "--steps", str(STEPS), "--perception", "ideal"]


def cli(*args):
    return subprocess.run([sys.executable, "-m", "testbed", *args], capture_output=True, text=True)


def read_rrd(path: Path) -> dict[str, list[dict]]:
    """entity path -> its rows (static ones with step None), ordered by step."""
    from rerun.chunk import RrdReader

    rows = defaultdict(list)
    for chunk in RrdReader(str(path)).store().stream():
        batch = chunk.to_record_batch()
        cols = {n: batch.column(n).to_pylist() for n in batch.schema.names
                if n not in ("rerun.controls.RowId", "sim_time")}
        for k in range(batch.num_rows):
            rows[str(chunk.entity_path)].append({n: v[k] for n, v in cols.items()})
    for v in rows.values():
        v.sort(key=lambda r: -1 if r.get("step") is None else r["step"])
    return rows


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec") / "run"
    r = cli("run", *RUN_ARGS, "--record", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


@needs_rerun
def test_folder_has_recording_and_layout(recorded):
    assert (recorded / "episode.rrd").stat().st_size > 0
    lay = json.loads((recorded / "layout.json").read_text())
    assert lay["size"] == [12.0, 8.0] and len(lay["targets"]) == 3 and len(lay["starts"]) == 2
    assert {b["kind"] for b in lay["boxes"]} == {"shelf", "pillar"}


@needs_rerun
def test_rerun_verifies_and_prints_it(recorded):
    for sub in ("verify", "print"):
        r = subprocess.run([sys.executable, "-m", "rerun", "rrd", sub, str(recorded / "episode.rrd")],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
    assert "robot/1/camera/rgb" in r.stdout + r.stderr


@needs_rerun
def test_recording_holds_every_frame_pose_and_entity(recorded):
    rows = read_rrd(recorded / "episode.rrd")
    metrics = json.loads((recorded / "metrics.json").read_text())
    for path in ("/world/floor", "/world/walls", "/world/obstacles", "/world/depot", "/world/targets",
                 "/comms/bits/edges", "/comms/bits/total", "/comms/packets/delivered",
                 "/robot/0/scene/anchors", "/robot/1/objects", "/robot/0/state", "/robot/1/camera/edges",
                 "/robot/0/bev_mask", "/robot/1/cov"):
        assert rows.get(path), path
    frames = [len(rows[f"/robot/{i}/camera/rgb"]) for i in (0, 1)]
    assert sum(frames) == metrics["detection_frames"] and frames[0] == frames[1]   # both alive throughout
    assert [len(rows[f"/robot/{i}/camera/depth"]) for i in (0, 1)] == frames
    trace = pq.read_table(recorded / "trace.parquet").to_pydict()
    for i in (0, 1):
        mine = [k for k, r in enumerate(trace["robot"]) if r == i]
        for which, (cx, cy, cyaw) in {"true": ("x_true", "y_true", "yaw_true"),
                                      "est": ("x_est", "y_est", "yaw_est")}.items():
            logged = rows[f"/robot/{i}/{which}"]
            assert [r["step"] for r in logged] == [trace["step"][k] for k in mine]
            xy = np.array([r["Transform3D:translation"][0][:2] for r in logged])
            yaw = np.array([r["Transform3D:rotation_axis_angle"][0]["angle"] for r in logged])
            np.testing.assert_allclose(xy, [[trace[cx][k], trace[cy][k]] for k in mine], atol=1e-5)
            np.testing.assert_allclose(yaw, [trace[cyaw][k] for k in mine], atol=1e-5)


@needs_rerun
def test_recording_changes_no_metric(recorded, tmp_path):
    from testbed.cli.main import resolve
    from testbed.runner import run_to_dir

    cfg = resolve("small", "semantic", 2, None, STEPS, "ideal", (), ())
    plain = run_to_dir(cfg, tmp_path / "plain", plot=False)
    live = json.loads((recorded / "metrics.json").read_text())
    assert what_it_computed(json.loads(json.dumps(plain))) == what_it_computed(live)
    assert not (tmp_path / "plain" / "episode.rrd").exists() and (tmp_path / "plain" / "layout.json").exists()


@needs_rerun
def test_replay_video_has_a_frame_per_step(recorded, tmp_path):
    import cv2

    r = cli("replay", str(recorded), "--out", str(tmp_path / "top.mp4"))
    assert r.returncode == 0, r.stderr
    cap = cv2.VideoCapture(str(tmp_path / "top.mp4"))
    assert cap.isOpened()
    n, first = 0, None
    while True:
        ok, img = cap.read()
        if not ok:
            break
        first = img if first is None else first
        n += 1
    assert n >= STEPS and first.shape[1] == 960 and first.std() > 10   # drawn, not blank


@needs_rerun
def test_replay_rrd_from_tables_matches_trace(recorded, tmp_path):
    r = cli("replay", str(recorded), "--rrd", str(tmp_path / "replay.rrd"))
    assert r.returncode == 0, r.stderr
    rows = read_rrd(tmp_path / "replay.rrd")
    assert "/robot/0/camera/rgb" not in rows and rows["/world/obstacles"] and rows["/comms/bits/semantic"]
    trace = pq.read_table(recorded / "trace.parquet").to_pydict()
    xs = [trace["x_est"][k] for k, r in enumerate(trace["robot"]) if r == 1]
    np.testing.assert_allclose([r["Transform3D:translation"][0][0] for r in rows["/robot/1/est"]], xs, atol=1e-5)
    assert len(rows["/robot/0/objects"]) == STEPS


@needs_rerun
def test_replay_of_a_sweep_run_by_id(recorded, tmp_path):
    shutil.copytree(recorded, tmp_path / "sw" / "runs" / "abc")
    r = cli("replay", str(tmp_path / "sw"), "--run", "abc", "--frame-png", str(tmp_path / "f.png"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "f.png").stat().st_size > 0
    for args in ([str(tmp_path / "sw")], [str(tmp_path / "sw"), "--run", "nope"], [str(tmp_path)],
                 [str(recorded), "--out", str(tmp_path / "x.avi")]):
        r = cli("replay", *args)
        assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "x.avi").exists()


def test_record_without_the_sdk_says_how_to_install(tmp_path):
    code = ("import sys, importlib.util as u; real = u.find_spec; "
            "u.find_spec = lambda n, *a: None if n == 'rerun' else real(n, *a); "
            "from testbed.cli.main import main; sys.exit(main(sys.argv[1:]))")
    r = subprocess.run([sys.executable, "-c", code, "run", "small", "--record", "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "testbed[viz]" in r.stderr and r.stderr.strip().count("\n") == 0
    assert not (tmp_path / "o").exists()


def test_trajectory_plot_draws_world_models(tmp_path):
    from types import SimpleNamespace

    import matplotlib.pyplot as plt

    from testbed import config
    from testbed.report.plots import draw_layout, trajectory_plot
    from testbed.sim import layout as layout_mod

    cfg = config.load("small", overrides=["world.models=[{path: table/table.urdf, x: 9.0, y: 2.0, "
                                          "footprint: [1.5, 1.0]}]"])
    lay = layout_mod.generate(cfg.world, 2, np.random.default_rng(0))
    fig, ax = plt.subplots()
    draw_layout(ax, lay)
    rects = [(round(p.get_x(), 3), round(p.get_y(), 3), p.get_width(), p.get_height()) for p in ax.patches]
    plt.close(fig)
    assert (8.25, 1.5, 1.5, 1.0) in rects
    path = np.array([[1.0, 3.0], [2.0, 3.5]])
    result = SimpleNamespace(layout=lay, true_paths=[path], est_paths=[path],
                             metrics={"world": "small", "mode": "none", "robots": 1, "seed": 0, "perception": "ideal",
                                      "targets_delivered": 0, "targets_total": 3, "steps": 1})
    trajectory_plot(result, tmp_path / "t.png")
    assert (tmp_path / "t.png").stat().st_size > 0


def test_layout_file_round_trip(tmp_path):
    from testbed import config
    from testbed.sim import layout as layout_mod
    from testbed.sim import layout_file

    cfg = config.load("warehouse", overrides=["world.models=[{path: table/table.urdf, x: 20.0, y: 3.0, yaw: 0.5}]"])
    lay = layout_mod.generate(cfg.world, 4, np.random.default_rng(3))
    layout_file.write(tmp_path / "layout.json", lay, cfg.world.models)
    back, models = layout_file.read(tmp_path / "layout.json")
    assert back == lay
    assert [(m.path, m.x, m.y, m.yaw, m.footprint) for m in models] == [("table/table.urdf", 20.0, 3.0, 0.5, (1.0, 1.0))]
