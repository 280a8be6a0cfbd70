"""Configuration of the RGB-D camera, wheel encoders and every noise term."""
from pydantic import Field

from testbed.settings_base import Section


class CameraConfig(Section):
    width: int = Field(128, ge=16, le=1024)
    height: int = Field(96, ge=16, le=1024)
    fov_deg: float = Field(80.0, gt=10, lt=170, description="vertical field of view")
    near_m: float = Field(0.1, gt=0)
    far_m: float = Field(12.0, gt=0)
    rate_hz: float = Field(2.0, gt=0, description="camera frames per simulated second")
    min_range_m: float = Field(0.3, ge=0, description="depth below this is invalid (NaN)")
    max_range_m: float = Field(8.0, gt=0, description="depth beyond this is invalid (NaN)")


class DepthNoiseConfig(Section):
    """Kinect-style axial/lateral noise (Nguyen et al. 2012), quantisation and dropout."""
    axial_a: float = Field(0.0012, ge=0, description="sigma_z = a + b (z - c)^2 [m]")
    axial_b: float = Field(0.0019, ge=0)
    axial_c: float = Field(0.4, ge=0)
    lateral_px: float = Field(0.8, ge=0, description="lateral sigma in pixels of a 640x480 "
                              "Kinect (f = 585 px), scaled to the camera's focal length")
    disparity_quant: float = Field(0.125, ge=0, description="disparity step, 1/8 px; 0 disables")
    baseline_focal: float = Field(35.13, gt=0, description="baseline*focal [m px] for disparity")
    dropout: float = Field(0.01, ge=0, le=1, description="random fraction of pixels lost")
    edge_dropout: float = Field(0.3, ge=0, le=1, description="loss probability at depth edges")
    edge_jump_m: float = Field(0.1, gt=0)


class RgbNoiseConfig(Section):
    sigma: float = Field(0.02, ge=0, description="additive Gaussian noise, fraction of full scale")
    exposure_sigma: float = Field(0.1, ge=0, description="per-frame gain variation (log-normal)")


class GyroConfig(Section):
    """A consumer MEMS gyro (Bosch BMI088 class: rate noise 0.014 deg/s/sqrt(Hz)), after a
    zero-rate calibration at rest and a one-off scale calibration."""
    enabled: bool = Field(True, description="the EKF predicts with the gyro's heading "
                          "increments and the wheels' distance; false: with wheel odometry alone")
    noise_density: float = Field(2.4e-4, ge=0, description="white rate noise [rad/s/sqrt(Hz)]")
    bias_std: float = Field(1.7e-4, ge=0, description="residual bias per robot [rad/s] "
                            "(0.01 deg/s)")
    bias_walk: float = Field(1e-5, ge=0, description="bias random walk [rad/s/sqrt(s)]")
    scale_std: float = Field(0.002, ge=0, description="relative scale-factor error per robot")


class SensorsConfig(Section):
    camera: CameraConfig = CameraConfig()
    depth_noise: DepthNoiseConfig = DepthNoiseConfig()
    rgb_noise: RgbNoiseConfig = RgbNoiseConfig()
    encoder_ticks_per_rev: int = Field(2048, ge=1)
    gyro: GyroConfig = GyroConfig()


class NoiseConfig(Section):
    """Odometry error model and a global multiplier (0 = noiseless, 1 = nominal).

    Nominal values are those of a small indoor robot whose odometry has been calibrated once
    (UMBmark-style): residual wheel-radius mismatch 0.1 % and track error 0.5 %, per-step
    random error a few percent. The alphas apply per control tick (10 Hz), so they are much
    smaller than Nav2's 0.2 defaults, which are per filter update and deliberately inflated.
    On the warehouse route this gives about 2 % drift of distance driven (1.4-4 m ATE over
    115 m); alphas of 0.02/0.005/0.02/0.005 with 0.5 % radius and 1 % track mismatch give
    6-12 %, which is an uncalibrated robot."""
    scale: float = Field(1.0, ge=0, description="multiplies every odometry and sensor noise term")
    alpha: tuple[float, float, float, float] = Field(
        (0.01, 0.001, 0.01, 0.001),
        description="probabilistic-robotics odometry alphas a1..a4, per control tick")
    wheel_radius_std: float = Field(0.001, ge=0, description="relative per-wheel radius mismatch")
    track_std: float = Field(0.005, ge=0, description="relative track-width mismatch")
    slip_accel: float = Field(0.02, ge=0, description="slip fraction per m/s^2 of acceleration")
    slip_turn: float = Field(0.02, ge=0, description="slip fraction per rad/s of turn rate")
