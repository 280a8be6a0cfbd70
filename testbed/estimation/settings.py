"""Configuration of the EKF and the KISS-ICP front end."""
from typing import Literal

from pydantic import Field

from testbed.settings_base import Section


class EstimationConfig(Section):
    icp_enabled: bool = True
    icp_max_range_m: float = Field(8.0, gt=0)
    icp_min_range_m: float = Field(0.3, ge=0)
    icp_voxel_m: float = Field(0.1, gt=0)
    floor_cut_m: float = Field(0.08, ge=0, description="drop points below this height, robot frame [m]")
    floor_cut_slope: float = Field(
        0.0, ge=0, description="the floor cut rises by this much per metre of range [m/m]")
    floor_level: bool = Field(True, description="level each cloud on its floor plane first "
                              "(the base pitches on its casters)")
    ceiling_cut_m: float = Field(2.0, gt=0, description="drop points above this height [m]")
    min_points: int = Field(150, ge=3, description="fewer points: registration is degenerate")
    gate_chi2: float = Field(11.34, gt=0, description="Mahalanobis gate, chi2 3 dof 99%")
    icp_sigma_xy: float = Field(0.05, gt=0)
    icp_sigma_theta: float = Field(0.02, gt=0)
    degeneracy_ratio: float = Field(
        0.05, gt=0, description="below this min/max eigenvalue ratio of the horizontal normal "
        "scatter (point-to-plane information on x, y) a frame is degenerate")
    icp_update: Literal["relative", "absolute"] = Field(
        "relative", description="EKF update with the ICP increment between frames (relative, "
        "stochastic cloning) or with the absolute ICP pose")
    icp_rel_sigma_xy: float = Field(0.02, gt=0, description="std of one ICP increment [m]")
    icp_sigma_follows_noise: bool = Field(
        True, description="above nominal noise (noise.scale > 1) icp_rel_sigma_xy grows with the "
        "scale, as the depth noise behind an increment's error does; on because a fixed 2 cm "
        "over-trusts ICP at 3x noise (docs/decisions/0012-icp-sigma-follows-noise.md)")
    icp_rel_sigma_theta: float = Field(0.007, gt=0, description="std of one ICP increment [rad]")
    icp_odom_gate_k: float = Field(
        4.0, gt=0, description="reject ICP increments more than this many sigmas "
        "(odometry + ICP) from the odometry increment")
    icp_reanchor_after: int = Field(
        3, ge=1, description="absolute updates: after this many EKF-gated frames in a row the "
        "ICP frame is moved so that its track continues from the filter's pose")
    max_turn_per_frame_rad: float = Field(
        0.4, gt=0, description="realistic perception: robots turn at most this much between "
        "camera frames (ICP keeps overlap with its map)")
    manhattan_heading: bool = Field(
        True, description="Manhattan-world prior: take the dominant wall direction of each "
        "frame as a heading measurement modulo 90 deg (walls, shelves, pillars and pallets "
        "run along the map axes); see estimation/manhattan.py")
    manhattan_min_strength: float = Field(
        0.85, ge=0, le=1, description="least agreement of the frame's wall normals on one "
        "axis pair (resultant length of 4x their angles) for a heading measurement")
    manhattan_min_pieces: int = Field(
        40, ge=1, description="least number of straight wall pieces (normal neighbourhoods "
        "of linearity > 0.9) for a heading measurement: a few, seen obliquely, can agree on "
        "a wrong direction")
    manhattan_sigma_rad: float = Field(
        0.01, gt=0, description="std of that heading measurement [rad]: the measured per-frame spread "
        "on the localize route, 0.53-0.59 deg, unbiased (docs/decisions/0009-camera-principal-point.md)")
    manhattan_max_correction_rad: float = Field(
        0.75, gt=0, le=0.785, description="a heading measurement further than this [rad] from "
        "the estimate is not used (near 45 deg, which axis the walls are becomes a guess); below "
        "45 deg the nearest axis is the right one, and a teammate's shove in the depot was "
        "measured to leave a 39 deg error")
    manhattan_confirm_frames: int = Field(
        4, ge=1, description="this many frames in a row that the filter's gate refused but "
        "that agree with each other on the axes: the filter's heading is off, and its "
        "variance is widened to take the correction")
    manhattan_confirm_tol_rad: float = Field(
        0.035, gt=0, description="those frames agree when each is within this of their mean [rad]")
    icp_planar: bool = Field(True, description="project each ICP pose to SE2 (x, y, yaw)")
    icp_initial_threshold_m: float = Field(0.5, gt=0,
                                           description="KISS-ICP adaptive threshold start")
    icp_min_motion_m: float = Field(0.05, ge=0,
                                    description="KISS-ICP min motion to adapt the threshold")
    icp_max_points_per_voxel: int = Field(10, ge=1,
                                          description="KISS-ICP map density (kiss default 20)")
    icp_max_iterations: int = Field(50, ge=1,
                                    description="KISS-ICP iterations cap (kiss default 500)")
    heading_bias_std: float = Field(
        0.0, ge=0, description="prior std of an odometry heading-bias state [rad/m] "
        "(wheel-radius mismatch, ~0.02); 0: no such state. Off by default: it also absorbs "
        "ICP's own rotation bias")
    heading_bias_walk: float = Field(0.001, ge=0,
                                     description="random walk of that bias [rad/m/sqrt(m)]")
    odom_cov_inflation: float = Field(
        5.0, gt=0, description="multiplies the odometry covariance (its systematic part is "
        "correlated over ticks)")
    heading_turn_std: float = Field(
        0.005, ge=0, description="heading std added per sqrt(radian) turned [rad/sqrt(rad)], times "
        "noise.scale: the gyro's systematic scale error (0.2 %), so a full turn adds 0.72 deg; 0 turns "
        "it off (docs/decisions/0005-heading-turn-term.md)")
    normal_neighbours: int = Field(8, ge=3, description="neighbours for the 2D normals of the "
                                   "degeneracy test")

    def for_noise(self, scale: float) -> "EstimationConfig":
        """The settings a robot's filter runs with under noise.scale: the turn term always follows
        the scale (the gyro's error does), the ICP increment's std above nominal only
        (icp_sigma_follows_noise)."""
        update = {"heading_turn_std": self.heading_turn_std * scale}
        if self.icp_sigma_follows_noise and scale > 1.0:
            update["icp_rel_sigma_xy"] = self.icp_rel_sigma_xy * scale
        return self.model_copy(update=update)
