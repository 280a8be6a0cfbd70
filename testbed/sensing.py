"""What one robot senses and estimates, per perception mode.

RealisticSensing: encoders -> noisy wheel odometry -> EKF predict; camera frames -> depth
and RGB noise -> KISS-ICP on the depth cloud -> EKF update; targets found by the detector
(perception/detectors.py: by colour in the noisy RGB-D unless configured otherwise). The
estimate returned is the EKF pose. IdealSensing (the ablation): the true pose, clean images,
targets from the segmentation mask unless configured otherwise."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from testbed.estimation.ate import RunningAte
from testbed.perception.detection import Detection
from testbed.perception.team_mask import team_mask
from testbed.scene.places import not_a_target_place
from testbed.sensors.camera_model import T_robot_camera, depth_to_points_robot

# the estimates scored every control tick, for the ATE: odom is the wheels alone,
# dead_reckoning what the EKF predicts with (wheels and gyro)
TRACKS = ("ekf", "odom", "dead_reckoning", "icp")
ICP_STRIDE = 2   # every second pixel: ~2,500 points a 128x96 frame, plenty for registration


@dataclass
class Seen:
    """One processed camera frame, as the robot has it: what it saw and where it believes it is."""
    pose: tuple[float, float, float]   # the pose estimate after this frame
    cov: np.ndarray            # its 3x3 covariance
    rgb: np.ndarray
    depth: np.ndarray          # metres, NaN invalid, own body removed
    detections: list[Detection]
    targets: np.ndarray        # bool HxW: pixels of detected targets
    teammates: np.ndarray      # bool HxW: pixels believed to be teammates


class IdealSensing:
    def __init__(self, robot, episode, targets):
        """targets: the detector (perception/detectors.py)."""
        self.robot, self.ep, self.targets = robot, episode, targets

    def control_tick(self, dt: float):
        pose = self.robot.true_pose()
        return pose, np.zeros((3, 3))

    def camera(self, frame, eye, agent) -> Seen:
        ep = self.ep
        seg = frame.seg
        depth = np.where(seg == self.robot.body, np.nan, frame.depth)
        pose = self.robot.true_pose()
        with ep.prof.stage("detection"):
            dets, targets = self.targets.detect(frame, eye, frame.rgb, depth, pose, self.robot,
                                                self.targets.labels(frame, frame.rgb))
        moving = [rb.body for rb, other in zip(ep.robots, ep.agents) if other.alive]
        return Seen(pose, np.zeros((3, 3)), frame.rgb, depth, dets, targets, np.isin(seg, moving))

    def ate(self) -> dict:
        return {}


class RealisticSensing:
    def __init__(self, robot, episode, index: int, rng: np.random.Generator, targets):
        """targets: the detector (perception/detectors.py)."""
        from testbed.estimation.icp import Localizer
        from testbed.sensors.depth_noise import DepthNoise
        from testbed.sensors.proprioception import Proprioception
        from testbed.sensors.rgb_noise import RgbNoise

        cfg = episode.cfg
        self.robot, self.ep, self.cfg = robot, episode, cfg
        start = np.array(robot.true_pose())   # the start pose is known; from here on, estimated
        r_odom, r_depth, r_rgb = rng.spawn(3)
        self.motion = Proprioception(cfg, robot, r_odom, start)
        self.loc = Localizer(cfg.estimation.for_noise(cfg.noise.scale), pose0=tuple(start),
                             threads=cfg.run.threads)
        cam = cfg.sensors.camera
        K = episode.camera.K
        self.K = K
        self.depth_noise = DepthNoise(cfg.sensors.depth_noise, K, cfg.noise.scale, r_depth,
                                      min_range_m=cam.min_range_m, max_range_m=cam.max_range_m)
        self.rgb_noise = RgbNoise(cfg.sensors.rgb_noise, cfg.noise.scale, r_rgb)
        self.T_robot_cam = T_robot_camera(robot.cam_x, robot.cam_z)
        self.targets = targets
        self.track = RunningAte(TRACKS)   # every control tick

    def control_tick(self, dt: float):
        st = self.motion.step(dt)
        self.loc.odom_tick(st.delta, st.cov, st.wheel_delta)
        self._record()
        return tuple(self.loc.pose_ekf), self.loc.cov

    def _record(self) -> None:
        loc = self.loc
        self.track.add(self.robot.true_pose()[:2], loc.pose_ekf[:2], loc.pose_odom[:2],
                       loc.pose_dead_reckoning[:2], loc.pose_icp[:2])

    def camera(self, frame, eye, agent) -> Seen:
        # a calibrated self-mask: the robot knows which pixels its own body covers
        prof = self.ep.prof
        clean = np.where(frame.seg == self.robot.body, np.nan, frame.depth)
        with prof.stage("noise"):
            depth = self.depth_noise.apply(clean)
            rgb = self.rgb_noise.apply(frame.rgb)
        team = team_mask(rgb)
        label = self.targets.labels(frame, rgb)   # target label per pixel, for ICP and detection
        with prof.stage("icp"):
            # teammates and boxes (carried ones ride on teammates) move: never register the
            # scan against them
            movable = team | (label >= 0)
            static = np.where(movable, np.nan, depth)
            self.loc.camera_frame(depth_to_points_robot(static, self.K, self.T_robot_cam, stride=ICP_STRIDE))
        pose, cov = tuple(self.loc.pose_ekf), self.loc.cov
        with prof.stage("detection"):
            dets, targets = self.targets.detect(frame, eye, rgb, depth, pose, self.robot, label)
        dets = [d for d in dets if not_a_target_place(agent, d.xyz) is None]
        return Seen(pose, cov, rgb, depth, dets, targets, team | self._teammate_pixels(depth, pose, agent))

    def position_fix(self, fix):
        """Fuse a position fix (scene/relocalize.py) into the filter; returns the new pose
        estimate and its covariance."""
        self.loc.position_fix(fix.z, fix.R)
        return tuple(self.loc.pose_ekf), self.loc.cov

    def _teammate_pixels(self, depth, pose, agent) -> np.ndarray:
        """Pixels whose point lies near a teammate's last known position."""
        mates = [m.xy for j, m in agent.know.teammates.items() if j != agent.id and not agent.silent(m)]
        mask = np.zeros(depth.shape, bool)
        if not mates:
            return mask
        from testbed.geometry import se2_matrix
        from testbed.sensors.camera_model import pixel_grid

        xn, yn = pixel_grid(self.K)
        ok = np.isfinite(depth)
        d = np.where(ok, depth, 0.0)
        pts_cam = np.stack([xn * d, yn * d, d], axis=-1)
        T = se2_matrix(*pose) @ self.T_robot_cam
        pts = pts_cam @ T[:3, :3].T + T[:3, 3]
        # only valid pixels can be marked: test those, and only against teammates whose disc
        # reaches the box around them (most of the team is out of view)
        px, py = pts[..., 0][ok], pts[..., 1][ok]
        if not len(px):
            return mask
        radius = self.cfg.robot.radius + 0.2
        reach = radius + 1e-6       # margin over the rounding of the differences below
        x_lo, x_hi, y_lo, y_hi = px.min(), px.max(), py.min(), py.max()
        near = np.zeros(len(px), bool)
        for mx, my in mates:
            if mx < x_lo - reach or mx > x_hi + reach or my < y_lo - reach or my > y_hi + reach:
                continue
            near |= np.hypot(px - mx, py - my) < radius
        mask[ok] = near
        return mask

    def ate(self) -> dict:
        return self.track.rmse()
