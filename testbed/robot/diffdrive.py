"""A differential-drive (or skid-steer) robot in PyBullet: spawn from any URDF by naming its
left and right wheel joints, drive by joint velocity control, read wheel angles and truth.

The robot's frame is the base frame turned by spec.base_yaw_offset, so that its x axis is the
direction it drives; poses, rotations and the camera all use the robot's frame. Wheel joint
velocities and angles are multiplied by spec.left_sign / right_sign, so that forward is positive."""
from __future__ import annotations

import math

import numpy as np
import pybullet as p

from testbed.assets import urdf_path
from testbed.config import ConfigError, Pose2D, RobotSpec
from testbed.robot import calibrate as calibration
from testbed.sim.quiet import quiet_stdout
from testbed.sim.world import yaw_of

WHEEL_FRICTION = 2.0   # rubber on concrete is about 1; 2 keeps traction under the acceleration limits


class DiffDriveRobot:
    def __init__(self, spec: RobotSpec, client: int, start: Pose2D, calibrate: bool | None = None):
        """calibrate: drive a copy of the spec in a private client first (robot/calibrate.py) and
        refuse it if it goes the wrong way; None follows spec.calibrate."""
        self.spec = spec
        self.client = client
        c = client
        if spec.calibrate if calibrate is None else calibrate:
            params = p.getPhysicsEngineParameters(physicsClientId=c)
            check_spec(spec, params["fixedTimeStep"], params["numSolverIterations"])
        # the base's rotation from the robot's frame (x forward)
        self._R_offset = np.array([[math.cos(spec.base_yaw_offset), -math.sin(spec.base_yaw_offset), 0.0],
                                   [math.sin(spec.base_yaw_offset), math.cos(spec.base_yaw_offset), 0.0],
                                   [0.0, 0.0, 1.0]])
        orn = p.getQuaternionFromEuler([0, 0, start.yaw - spec.base_yaw_offset])
        with quiet_stdout():
            try:
                self.body = p.loadURDF(urdf_path(spec.urdf), [start.x, start.y, spec.base_z + spec.wheel_radius],
                                       orn, globalScaling=spec.scale, physicsClientId=c)
            except p.error as e:
                raise ConfigError(f"cannot load robot URDF {spec.urdf}: {e}") from None
        names = {p.getJointInfo(self.body, j, physicsClientId=c)[1].decode(): j
                 for j in range(p.getNumJoints(self.body, physicsClientId=c))}
        links = {p.getJointInfo(self.body, j, physicsClientId=c)[12].decode(): j
                 for j in range(p.getNumJoints(self.body, physicsClientId=c))}
        missing = [n for n in spec.left_wheels + spec.right_wheels if n not in names]
        if missing:
            raise ConfigError(f"robot URDF {spec.urdf} has no joint named {missing[0]}")
        self.left = [names[n] for n in spec.left_wheels]
        self.right = [names[n] for n in spec.right_wheels]
        self.wheels = self.left + self.right
        self.camera_link = links.get(spec.camera_link, -1)
        # free every other joint's default motor so passive joints (casters) roll
        for j in range(p.getNumJoints(self.body, physicsClientId=c)):
            if j not in self.wheels and p.getJointInfo(self.body, j, physicsClientId=c)[2] != p.JOINT_FIXED:
                p.setJointMotorControl2(self.body, j, p.VELOCITY_CONTROL, force=0, physicsClientId=c)
        for j in self.wheels:
            p.changeDynamics(self.body, j, lateralFriction=WHEEL_FRICTION, physicsClientId=c)
        for j in range(-1, p.getNumJoints(self.body, physicsClientId=c)):
            if j not in self.wheels:
                p.changeDynamics(self.body, j, lateralFriction=0.0, physicsClientId=c)
        self.v_cmd = self.w_cmd = 0.0        # what the wheels do now
        self.v_target = self.w_target = 0.0  # what the controller asked for
        self.cam_x, self.cam_z = self._camera_mount()

    # ------------------------------------------------------------------ command

    def command(self, v: float, w: float, dt: float | None = None) -> None:
        """Ask for forward speed v [m/s] and turn rate w [rad/s], limited by the spec.
        With dt, also actuate once for dt (callers that do not actuate every physics step)."""
        s = self.spec
        self.v_target = float(np.clip(v, -s.max_speed, s.max_speed))
        self.w_target = float(np.clip(w, -s.max_omega, s.max_omega))
        if dt is not None:
            self.actuate(dt)

    def actuate(self, dt: float) -> None:
        """Every physics step: ramp towards the target within the acceleration limits (a
        jump in wheel speed would make the wheels slip) and set the wheel joint velocities."""
        s = self.spec
        dv, dw = s.max_accel * dt, s.max_alpha * dt
        self.v_cmd = float(np.clip(self.v_target, self.v_cmd - dv, self.v_cmd + dv))
        self.w_cmd = float(np.clip(self.w_target, self.w_cmd - dw, self.w_cmd + dw))
        r = s.wheel_radius * s.scale
        half = s.track * s.scale / 2
        wl = (self.v_cmd - self.w_cmd * half) / r
        wr = (self.v_cmd + self.w_cmd * half) / r
        vel = [s.left_sign * wl] * len(self.left) + [s.right_sign * wr] * len(self.right)
        p.setJointMotorControlArray(self.body, self.wheels, p.VELOCITY_CONTROL, targetVelocities=vel,
                                    forces=[s.wheel_force] * len(self.wheels), physicsClientId=self.client)

    def stop(self) -> None:
        self.v_cmd = self.w_cmd = self.v_target = self.w_target = 0.0
        p.setJointMotorControlArray(self.body, self.wheels, p.VELOCITY_CONTROL,
                                    targetVelocities=[0.0] * len(self.wheels),
                                    forces=[self.spec.wheel_force] * len(self.wheels), physicsClientId=self.client)

    # ------------------------------------------------------------------ truth and encoders

    def wheel_angles(self) -> tuple[float, float]:
        """Mean joint angle of the left and of the right wheels [rad]."""
        states = p.getJointStates(self.body, self.wheels, physicsClientId=self.client)
        a = [s[0] for s in states]
        n = len(self.left)
        return self.spec.left_sign * float(np.mean(a[:n])), self.spec.right_sign * float(np.mean(a[n:]))

    def true_pose(self) -> tuple[float, float, float]:
        pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        if not self.spec.base_yaw_offset:
            return pos[0], pos[1], yaw_of(orn)
        yaw = yaw_of(orn) + self.spec.base_yaw_offset
        return pos[0], pos[1], math.atan2(math.sin(yaw), math.cos(yaw))

    def true_pose3d(self) -> tuple[np.ndarray, np.ndarray]:
        """Base position and the robot frame's rotation (x forward)."""
        pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        R = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        return np.asarray(pos), (R @ self._R_offset if self.spec.base_yaw_offset else R)

    def _camera_mount(self) -> tuple[float, float]:
        """Camera position as (forward offset in the base frame, height above the ground)."""
        if self.camera_link < 0:
            return self.spec.camera_x, self.spec.camera_height
        st = p.getLinkState(self.body, self.camera_link, computeForwardKinematics=True,
                            physicsClientId=self.client)
        pos, R = self.true_pose3d()
        return float((R.T @ (np.asarray(st[4]) - pos))[0]), float(st[4][2])

    def camera_eye(self) -> tuple[np.ndarray, np.ndarray]:
        """World position of the camera and the base rotation (the camera looks along +x)."""
        pos, R = self.true_pose3d()
        if self.camera_link >= 0:
            st = p.getLinkState(self.body, self.camera_link, computeForwardKinematics=True,
                                physicsClientId=self.client)
            return np.asarray(st[4]), R
        eye = pos + R @ np.array([self.cam_x, 0.0, 0.0])
        eye[2] = self.cam_z  # flat floor at z = 0
        return eye, R


def calibrate_spec(spec: RobotSpec, time_step: float = 1 / 120,
                   solver_iterations: int = 50) -> calibration.Calibration:
    """What a short forward drive and a turn of `spec` show (robot/calibrate.py), in a private client."""
    return calibration.calibrate(spec, lambda c, pose: DiffDriveRobot(spec, c, pose, calibrate=False),
                                 time_step, solver_iterations)


def check_spec(spec: RobotSpec, time_step: float, solver_iterations: int) -> calibration.Calibration:
    """calibrate_spec once per process and spec; ConfigError for a robot that goes the wrong way."""
    return calibration.check(spec, lambda c, pose: DiffDriveRobot(spec, c, pose, calibrate=False),
                             time_step, solver_iterations)
