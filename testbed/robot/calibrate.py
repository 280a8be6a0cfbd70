"""A short calibration drive of a robot spec in a private PyBullet client: command forward, then
a positive (counter-clockwise) turn, read how the base moved, and refuse a spec whose commanded
motion goes elsewhere, naming the setting to fix. The episode's world, its bodies and its random
numbers are never touched."""
from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass

import pybullet as p

from testbed.config import ConfigError, Pose2D, RobotSpec
from testbed.geometry import wrap_angle

DRIVE_S = 0.4        # each manoeuvre lasts this long: the diffbot covers 0.1 m and turns 0.3 rad
SETTLE_S = 0.1       # let a robot spawned at its nominal height come to rest on the floor first
MAX_CHECK_SPEED = 0.3     # m/s commanded forward (or the spec's top speed if lower)
MAX_CHECK_OMEGA = 1.0     # rad/s commanded turn (or the spec's top turn rate if lower)
MOVED_FRACTION = 0.25     # a robot covering under this share of the commanded distance does not move
SHIPPED_URDF = RobotSpec().urdf   # the diffbot


@dataclass(frozen=True)
class Calibration:
    """What the drive found, in the robot's frame (forward = the spec's base_yaw_offset)."""
    forward_m: float          # displacement along the robot's heading while commanded forward
    sideways_m: float         # displacement to its left while commanded forward
    yaw_in_forward_rad: float  # heading change while commanded forward (a one-sided wheel sign)
    turn_rad: float           # heading change while commanded a positive turn
    commanded_m: float        # distance the forward command asks for
    commanded_turn_rad: float  # heading change the turn command asks for
    odometry_ratio: float     # wheel-encoder distance over the true distance while going forward
    motion_angle_rad: float   # direction the base moved, as an angle in the base frame

    def problem(self, spec: RobotSpec) -> str | None:
        """The one-line reason to refuse the spec, or None."""
        moved = math.hypot(self.forward_m, self.sideways_m)
        if abs(self.yaw_in_forward_rad) > 0.5 * abs(self.turn_rad) and moved < MOVED_FRACTION * self.commanded_m:
            side = "left" if self.yaw_in_forward_rad > 0 else "right"
            return (f"commanded forward, it spins in place ({self.yaw_in_forward_rad:+.2f} rad): its {side} wheels "
                    f"turn backward; set robot.{side}_sign={-getattr(spec, f'{side}_sign')}")
        if moved < MOVED_FRACTION * self.commanded_m:
            return (f"commanded {self.commanded_m:.2f} m forward, it moved {moved:.3f} m: check robot.left_wheels, "
                    "robot.right_wheels, robot.wheel_radius and robot.wheel_force")
        if self.forward_m < abs(self.sideways_m) or self.forward_m <= 0:
            return (f"commanded forward, it drives along its base's {_direction(self.motion_angle_rad)}: set "
                    f"robot.base_yaw_offset={self.motion_angle_rad:.4f}")
        if self.turn_rad <= 0:
            return (f"a positive (counter-clockwise) turn turns it clockwise ({self.turn_rad:+.2f} rad): swap "
                    "robot.left_wheels and robot.right_wheels")
        return None

    def summary(self) -> str:
        return (f"forward {self.forward_m:.3f} m of {self.commanded_m:.3f} m commanded ({self.sideways_m:+.3f} m "
                f"sideways), turn {self.turn_rad:+.2f} rad of {self.commanded_turn_rad:+.2f} rad commanded, wheel odometry {self.odometry_ratio:.2f}x the truth")


def _direction(angle: float) -> str:
    """'+x', '-y', ... for an angle near an axis, else the angle itself."""
    for name, a in (("+x", 0.0), ("+y", math.pi / 2), ("-x", math.pi), ("-x", -math.pi), ("-y", -math.pi / 2)):
        if abs(angle - a) < 0.2:
            return f"{name} axis"
    return f"direction {angle:.2f} rad"


def calibrate(spec: RobotSpec, spawn: Callable[[int, Pose2D], object], time_step: float = 1 / 120,
              solver_iterations: int = 50) -> Calibration:
    """Drive `spec` forward, then turn it, on a flat floor in a new DIRECT client; spawn(client,
    pose) makes the robot (a DiffDriveRobot of spec without calibration)."""
    c = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setTimeStep(time_step, physicsClientId=c)
        p.setPhysicsEngineParameter(numSolverIterations=solver_iterations, physicsClientId=c)
        floor = p.createCollisionShape(p.GEOM_BOX, halfExtents=[10, 10, 0.05], physicsClientId=c)
        p.createMultiBody(0, floor, basePosition=[0, 0, -0.05], physicsClientId=c)
        robot = spawn(c, Pose2D(x=0.0, y=0.0, yaw=0.0))

        def drive(v: float, w: float, seconds: float) -> None:
            robot.command(v, w)
            for _ in range(max(1, round(seconds / time_step))):
                robot.actuate(time_step)
                p.stepSimulation(physicsClientId=c)

        drive(0.0, 0.0, SETTLE_S)
        v = min(MAX_CHECK_SPEED, spec.max_speed)
        x0, y0, yaw0 = robot.true_pose()
        wheels0 = robot.wheel_angles()
        drive(v, 0.0, DRIVE_S)
        x1, y1, yaw1 = robot.true_pose()
        wheels1 = robot.wheel_angles()
        robot.stop()
        drive(0.0, 0.0, SETTLE_S)
        _, _, yaw2 = robot.true_pose()
        drive(0.0, min(MAX_CHECK_OMEGA, spec.max_omega), DRIVE_S)
        _, _, yaw3 = robot.true_pose()
    finally:
        p.disconnect(c)
    dx, dy = x1 - x0, y1 - y0
    fwd = dx * math.cos(yaw0) + dy * math.sin(yaw0)
    side = -dx * math.sin(yaw0) + dy * math.cos(yaw0)
    r = spec.wheel_radius * spec.scale
    odo = r * 0.5 * ((wheels1[0] - wheels0[0]) + (wheels1[1] - wheels0[1]))
    moved = math.hypot(dx, dy)
    w = min(MAX_CHECK_OMEGA, spec.max_omega)
    return Calibration(forward_m=fwd, sideways_m=side, yaw_in_forward_rad=wrap_angle(yaw1 - yaw0),
                       turn_rad=wrap_angle(yaw3 - yaw2), commanded_m=_ramped(v, spec.max_accel),
                       commanded_turn_rad=_ramped(w, spec.max_alpha),
                       odometry_ratio=odo / moved if moved > 1e-6 else float("nan"),
                       motion_angle_rad=wrap_angle(math.atan2(side, fwd) + spec.base_yaw_offset))


def _ramped(speed: float, accel: float) -> float:
    """How far DRIVE_S of a command reaches: a ramp at accel up to speed, then speed."""
    t_ramp = min(DRIVE_S, speed / accel)
    return speed * (DRIVE_S - t_ramp) + 0.5 * accel * t_ramp ** 2


_checked: dict[tuple, Calibration] = {}


def check(spec: RobotSpec, spawn: Callable[[int, Pose2D], object], time_step: float,
          solver_iterations: int) -> Calibration:
    """The calibration of `spec`, once per process for each spec and physics setting (said in one
    line on stderr, except for the shipped diffbot); raises ConfigError (one line) for a robot that does not drive forward or
    turns the wrong way."""
    key = (spec.model_dump_json(), round(time_step, 9), solver_iterations)
    if key not in _checked:
        cal = calibrate(spec, spawn, time_step, solver_iterations)
        problem = cal.problem(spec)
        if problem:
            raise ConfigError(f"robot {spec.urdf}: {problem}")
        if spec.urdf != SHIPPED_URDF:   # the shipped robot's drive is tested; a user's is worth a line
            sys.stderr.write(f"testbed: robot {spec.urdf} calibrated: {cal.summary()}\n")
        _checked[key] = cal
    return _checked[key]
