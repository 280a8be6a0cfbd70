"""Whole episodes on the small world (ideal perception): a few seconds each."""
import json

import numpy as np
import pytest

from testbed import config
from testbed.runner import run_to_dir
from conftest import what_it_computed



def test_small_oracle_completes_and_writes_outputs(tmp_path):
    cfg = config.load("small", overrides=["perception.mode=ideal"], mode="oracle")
    m = run_to_dir(cfg, tmp_path / "run")
    assert m["completed"] and m["targets_delivered"] == m["targets_total"] == 3
    for f in ("metrics.json", "config.yaml", "trace.parquet", "trajectories.png"):
        assert (tmp_path / "run" / f).is_file()
    saved = json.loads((tmp_path / "run" / "metrics.json").read_text())
    for key in ("world", "mode", "robots", "seed", "completed", "steps", "sim_time_s", "targets_total",
                "targets_delivered", "distance_m", "distance_m_by_robot", "comm_bits",
                "discovery_to_delivery_steps", "wall_s"):
        assert key in saved
    assert saved["sim_time_s"] == pytest.approx(saved["steps"] * cfg.rates.step_s)
    # the effective config is saved and reloads to the same config
    assert config.validate(config.read_yaml(tmp_path / "run" / "config.yaml")) == cfg


def test_same_seed_same_metrics(tmp_path):
    cfg = config.load("small", overrides=["perception.mode=ideal", "run.max_steps=60"], mode="none", seed=3)
    a = run_to_dir(cfg, tmp_path / "a", plot=False)
    b = run_to_dir(cfg, tmp_path / "b", plot=False)
    assert what_it_computed(a) == what_it_computed(b)


def test_interrupted_run_leaves_no_metrics(tmp_path, monkeypatch):
    from testbed import episode

    def boom(self):
        raise KeyboardInterrupt
    monkeypatch.setattr(episode.Episode, "run", boom)
    out = tmp_path / "r"
    out.mkdir()
    (out / "metrics.json").write_text("{}")  # an older result in a folder being rerun
    cfg = config.load("small", overrides=["perception.mode=ideal"], mode="oracle")
    with pytest.raises(KeyboardInterrupt):
        run_to_dir(cfg, out)
    assert not (out / "metrics.json").exists()
    assert not list(out.glob("*.part"))


def test_third_party_urdf_robot_completes(tmp_path):
    """Husky from pybullet_data: four wheels, skid steer, named by its own joints."""
    cfg = config.load("small", overrides=[
        "perception.mode=ideal", "run.max_steps=250", "world.targets.count=1", "robot.urdf=husky/husky.urdf",
        "robot.left_wheels=[front_left_wheel, rear_left_wheel]",
        "robot.right_wheels=[front_right_wheel, rear_right_wheel]",
        "robot.wheel_radius=0.1651", "robot.track=0.555", "robot.camera_link=none", "robot.camera_height=0.5", "robot.camera_x=0.5",
        "robot.radius=0.45", "robot.payload_z=0.25", "robot.max_speed=0.8", "robot.wheel_force=60",
        "robot.reach_m=0.9"], mode="oracle", robots=1)
    m = run_to_dir(cfg, tmp_path / "husky", plot=False)
    assert m["completed"], m


def test_trace_holds_the_filters_pose_spread(tmp_path):
    import numpy as np
    import pyarrow.parquet as pq

    spread, metrics = {}, {}
    for mode in ("realistic", "ideal"):
        cfg = config.load("small", overrides=[f"perception.mode={mode}", "run.max_steps=12"], mode="none", robots=1)
        metrics[mode] = run_to_dir(cfg, tmp_path / mode, plot=False)
        t = pq.read_table(tmp_path / mode / "trace.parquet").to_pydict()
        spread[mode] = np.array([t["sd_x_est"], t["sd_y_est"], t["sd_yaw_est"]])
    assert np.all(spread["realistic"][:, -1] > 0) and np.all(spread["ideal"] == 0)   # ideal: the true pose
    ates = ("ate_ekf_m", "ate_odom_m", "ate_dead_reckoning_m", "ate_icp_m")
    assert all(np.isfinite(metrics["realistic"][k]) and metrics["realistic"][k] > 0 for k in ates)
    assert not any(k in metrics["ideal"] for k in ates)


def test_frame_pipeline_returns_its_estimate_and_leaves_the_agent_alone():
    from testbed.episode import Episode

    cfg = config.load("small", overrides=["perception.mode=realistic"], mode="none", max_steps=1, seed=0)
    ep = Episode(cfg)
    try:
        a = ep.agents[0]
        before = (a.pose, a.cov.copy())
        frame = ep.pipelines[0].observe(0.0, a)
        assert a.pose == before[0] and np.array_equal(a.cov, before[1])   # the agent is not written
        true = ep.robots[0].true_pose()
        assert len(frame.seen.pose) == 3 and np.hypot(frame.seen.pose[0] - true[0], frame.seen.pose[1] - true[1]) < 0.2
        assert frame.seen.cov.shape == (3, 3) and frame.seen.depth.shape == frame.image.depth.shape
    finally:
        ep.world.close()
