"""Depth and RGB noise models have the statistics their formulas say."""
import numpy as np
import pytest

from testbed.sensors.camera_model import Intrinsics
from testbed.sensors.depth_noise import DepthNoise, axial_sigma
from testbed.sensors.rgb_noise import RgbNoise
from testbed.sensors.settings import DepthNoiseConfig, RgbNoiseConfig

H, W = 240, 320
K = Intrinsics.from_fov(W, H, 80.0)
ONLY_AXIAL = dict(lateral_px=0.0, disparity_quant=0.0, dropout=0.0, edge_dropout=0.0)
NO_NOISE = dict(ONLY_AXIAL, axial_a=0.0, axial_b=0.0)


def noise(scale=1.0, seed=0, lo=0.0, hi=np.inf, **cfg):
    return DepthNoise(DepthNoiseConfig(**cfg), K, scale, np.random.default_rng(seed), lo, hi)


@pytest.mark.parametrize("z", [0.6, 1.5, 3.0, 5.0, 7.0])
def test_axial_noise_mean_and_std(z):
    cfg = DepthNoiseConfig(**ONLY_AXIAL)
    out = noise(**ONLY_AXIAL).apply(np.full((H, W), z, np.float32)).astype(np.float64)
    n = out.size
    sigma = cfg.axial_a + cfg.axial_b * (z - cfg.axial_c) ** 2
    assert np.isfinite(out).all()
    assert abs(out.mean() - z) < 4 * sigma / np.sqrt(n) + 1e-6  # float32 rounding
    assert out.std() == pytest.approx(sigma, rel=0.03)
    assert axial_sigma(cfg, np.array(z)) == pytest.approx(sigma)


def test_axial_noise_scales():
    cfg = DepthNoiseConfig(**ONLY_AXIAL)
    out = noise(scale=2.5, **ONLY_AXIAL).apply(np.full((H, W), 4.0, np.float32))
    assert out.std() == pytest.approx(2.5 * float(axial_sigma(cfg, np.array(4.0))), rel=0.03)


def test_random_dropout_fraction():
    cfg = dict(ONLY_AXIAL, dropout=0.1)
    out = noise(**cfg).apply(np.full((H, W), 2.0, np.float32))
    assert np.isnan(out).mean() == pytest.approx(0.1, abs=0.005)
    out = noise(scale=0.5, **cfg).apply(np.full((H, W), 2.0, np.float32))
    assert np.isnan(out).mean() == pytest.approx(0.05, abs=0.004)


def test_edge_dropout_only_at_jumps():
    depth = np.full((H, W), 1.0, np.float32)
    depth[:, W // 2:] = 3.0                      # a 2 m jump between two columns
    cfg = dict(ONLY_AXIAL, edge_dropout=0.3, edge_jump_m=0.1)
    out = noise(**cfg).apply(depth)
    edge_cols = np.isnan(out[:, W // 2 - 1:W // 2 + 1])
    assert edge_cols.mean() == pytest.approx(0.3, abs=0.05)
    assert np.isnan(out[:, :W // 2 - 1]).sum() == 0 and np.isnan(out[:, W // 2 + 1:]).sum() == 0


def test_disparity_quantisation_steps():
    cfg = dict(NO_NOISE, disparity_quant=0.125)
    depth = np.random.default_rng(1).uniform(0.5, 8.0, (H, W)).astype(np.float32)
    out = noise(**cfg).apply(depth).astype(np.float64)
    steps = 35.13 / out / 0.125
    assert np.allclose(steps, np.rint(steps), atol=1e-3)
    # the error is at most half a disparity step: about z^2 q / (2 bf)
    z = depth.astype(np.float64)
    assert np.all(np.abs(out - z) <= z ** 2 * 0.125 / (2 * 35.13) * 1.05 + 1e-5)


def test_lateral_jitter_spread():
    cols = np.arange(W, dtype=np.float32)
    ramp = np.tile(1.0 + 0.01 * cols, (H, 1)).astype(np.float32)  # depth grows 1 cm a column
    K_kinect = Intrinsics(W, H, 585.0, 585.0, (W - 1) / 2, (H - 1) / 2)  # the reference focal
    out = DepthNoise(DepthNoiseConfig(**dict(NO_NOISE, lateral_px=0.8)), K_kinect, 1.0,
                     np.random.default_rng(0)).apply(ramp)
    shift = ((out - ramp) / 0.01)[:, 5:-5]
    assert np.allclose(shift, np.rint(shift), atol=1e-2)  # nearest-pixel sampling
    # std of a rounded N(0, 0.8) is about sqrt(0.8^2 + 1/12)
    assert shift.std() == pytest.approx(np.sqrt(0.64 + 1 / 12), rel=0.05)


def test_lateral_sigma_is_an_angle():
    """0.8 px of the 640x480 Kinect is 0.8 * fx / 585 px of a smaller rendered image."""
    small = Intrinsics.from_fov(128, 96, 80.0)
    n = DepthNoise(DepthNoiseConfig(lateral_px=0.8), small, 1.0, np.random.default_rng(0))
    assert n.lateral_sigma_px == pytest.approx(0.8 * small.fx / 585.0)
    assert n.lateral_sigma_px < 0.1


def test_scale_zero_is_identity_except_clipping():
    rng = np.random.default_rng(2)
    depth = rng.uniform(0.1, 10.0, (H, W)).astype(np.float32)
    depth[::7, ::5] = np.nan
    depth[::11, ::3] = np.inf
    out = noise(scale=0.0, lo=0.3, hi=8.0).apply(depth)
    valid = np.isfinite(depth) & (depth >= 0.3) & (depth <= 8.0)
    assert np.array_equal(out[valid], depth[valid])
    assert np.isnan(out[~valid]).all()
    assert out.dtype == np.float32 and out.shape == depth.shape


def test_invalid_inputs_stay_invalid_with_full_noise():
    depth = np.full((H, W), 2.0, np.float32)
    depth[10:20] = np.nan
    depth[30:40] = np.inf
    depth[50:60] = -np.inf
    depth[70:80] = 0.0
    depth[90:100] = -1.0
    out = noise(lateral_px=0.0).apply(depth)
    for r in (10, 30, 50, 70, 90):
        assert np.isnan(out[r:r + 10]).all()
    assert np.isnan(out).mean() < 0.5


def test_range_clipping():
    depth = np.linspace(0.05, 12.0, H * W, dtype=np.float32).reshape(H, W)
    out = noise(lo=0.3, hi=8.0).apply(depth)
    ok = np.isfinite(out)
    assert out[ok].min() >= 0.3 and out[ok].max() <= 8.0


def test_same_seed_same_noise():
    depth = np.full((H, W), 3.0, np.float32)
    assert np.array_equal(noise(seed=5).apply(depth), noise(seed=5).apply(depth), equal_nan=True)


def test_rgb_scale_zero_identity():
    img = np.random.default_rng(0).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    out = RgbNoise(RgbNoiseConfig(), 0.0, np.random.default_rng(0)).apply(img)
    assert out.dtype == np.uint8 and np.array_equal(out, img)


def test_rgb_additive_noise_and_gain():
    img = np.full((200, 200, 3), 128, np.uint8)
    out = RgbNoise(RgbNoiseConfig(sigma=0.02, exposure_sigma=0.0), 1.0,
                   np.random.default_rng(0)).apply(img).astype(float)
    assert out.mean() == pytest.approx(128, abs=0.3)
    assert out.std() == pytest.approx(np.sqrt((0.02 * 255) ** 2 + 1 / 12), rel=0.05)
    gains = [RgbNoise(RgbNoiseConfig(sigma=0.0, exposure_sigma=0.1), 1.0,
                      np.random.default_rng(s)).apply(img).mean() / 128 for s in range(300)]
    assert np.std(np.log(gains)) == pytest.approx(0.1, rel=0.15)
