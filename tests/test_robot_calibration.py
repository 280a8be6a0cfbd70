"""The calibration drive: it finds the diffbot going forward, refuses pybullet_data's r2d2 as
its URDF comes (it drives along its base's -y and turns the wrong way), and accepts r2d2 with
its heading and wheel signs in the spec."""
import math
from pathlib import Path

import pybullet as p
import pytest

from testbed import config
from testbed.config import ConfigError, Pose2D, RobotSpec
from testbed.robot.diffdrive import DiffDriveRobot
from testbed.robot.diffdrive import calibrate_spec as calibrate
from testbed.robot.diffdrive import check_spec as check

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "robots"
R2D2 = config.read_yaml(EXAMPLES / "r2d2.yaml")["robot"]
RAW_R2D2 = {k: v for k, v in R2D2.items() if k not in ("base_yaw_offset", "left_sign", "right_sign")}


def test_diffbot_drives_forward_and_turns_left():
    cal = calibrate(RobotSpec())
    assert cal.forward_m == pytest.approx(cal.commanded_m, rel=0.15)
    assert abs(cal.sideways_m) < 0.01 and cal.turn_rad > 0.1
    assert cal.problem(RobotSpec()) is None


def test_raw_r2d2_is_refused_naming_the_offset():
    spec = RobotSpec(**RAW_R2D2)
    cal = calibrate(spec)
    assert cal.motion_angle_rad == pytest.approx(-math.pi / 2, abs=0.05)
    with pytest.raises(ConfigError, match=r"base's -y axis: set robot.base_yaw_offset=-1.57"):
        check(spec, 1 / 120, 50)


def test_r2d2_with_offset_only_turns_the_wrong_way():
    spec = RobotSpec(**RAW_R2D2, base_yaw_offset=-math.pi / 2)
    assert "swap robot.left_wheels and robot.right_wheels" in calibrate(spec).problem(spec)


def test_one_reversed_side_is_named():
    spec = RobotSpec(**{**R2D2, "left_sign": 1})
    assert "set robot.left_sign=-1" in calibrate(spec).problem(spec)


def test_r2d2_with_its_heading_and_signs_is_accepted():
    spec = RobotSpec(**R2D2)
    cal = check(spec, 1 / 120, 50)
    assert cal.forward_m > 0.8 * cal.commanded_m and cal.turn_rad > 0.1
    assert 0.9 < cal.odometry_ratio < 1.1


def test_robot_frame_follows_the_offset():
    """Truth poses, rotations and encoders are in the robot's frame: spawned facing +x, r2d2's
    heading reads 0 and its base turned by the offset; driving forward adds to both encoders."""
    c = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.createMultiBody(0, p.createCollisionShape(p.GEOM_BOX, halfExtents=[5, 5, 0.05], physicsClientId=c),
                          basePosition=[0, 0, -0.05], physicsClientId=c)
        robot = DiffDriveRobot(RobotSpec(**R2D2), c, Pose2D(x=0, y=0, yaw=0.3), calibrate=False)
        assert robot.true_pose()[2] == pytest.approx(0.3, abs=1e-6)
        _, R = robot.true_pose3d()
        assert R[:2, 0] == pytest.approx([math.cos(0.3), math.sin(0.3)], abs=1e-6)
        before = robot.wheel_angles()
        robot.command(0.3, 0.0)
        for _ in range(60):
            robot.actuate(1 / 240)
            p.stepSimulation(physicsClientId=c)
        after = robot.wheel_angles()
        assert after[0] > before[0] and after[1] > before[1]
        x, y, _ = robot.true_pose()
        assert x * math.cos(0.3) + y * math.sin(0.3) > 0.02
    finally:
        p.disconnect(c)


def test_cli_refuses_raw_r2d2_in_one_line(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "testbed", "run", "small", "--perception", "ideal", "--mode", "oracle",
                        "--robots", "1", "--steps", "2", "--no-plot", "--out", str(out),
                        "--config", str(EXAMPLES / "r2d2.yaml"), "--set", "robot.base_yaw_offset=0",
                        "--set", "robot.left_sign=1", "--set", "robot.right_sign=1"], capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    errors = [line for line in r.stderr.splitlines() if line.startswith("testbed: error:")]
    assert len(errors) == 1 and "robot.base_yaw_offset=-1.57" in errors[0] and "Traceback" not in r.stderr
    assert not out.exists()


def test_r2d2_with_its_heading_in_the_spec_completes_a_mission(tmp_path):
    """The robot frame carries through the episode: planning, camera, odometry and pickup."""
    from testbed.runner import run_to_dir

    cfg = config.load("small", [str(EXAMPLES / "r2d2.yaml")],
                      ["perception.mode=ideal", "run.max_steps=200", "world.targets.count=1"], mode="oracle", robots=1)
    m = run_to_dir(cfg, tmp_path / "r2d2", plot=False)
    assert m["completed"] and m["targets_delivered"] == 1, m
