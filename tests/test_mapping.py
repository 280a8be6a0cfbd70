"""Column rays from a depth image: free space ends at the nearest obstacle, and floor or
obstacles beyond free_range do not mark anything free beyond it."""
import numpy as np
import pytest

from testbed.perception.mapping import ColumnRays
from testbed.sensors.camera_model import Intrinsics, pixel_grid

CAM_Z = 0.4


def wall_depth(K, dist):
    """Depth of a flat floor with a vertical wall `dist` ahead of the camera (camera frame)."""
    xn, yn = pixel_grid(K)
    floor = np.where(yn > 0, CAM_Z / np.maximum(yn, 1e-9), np.inf)   # rows below the horizon
    return np.minimum(floor, dist).astype(np.float32)


@pytest.mark.parametrize("dist, free, hit", [(3.0, 6.0, True), (7.5, 6.0, False)])
def test_free_range_caps_the_rays(dist, free, hit):
    K = Intrinsics.from_fov(64, 48, 80.0)
    rays = ColumnRays(K, 0.0, CAM_Z, max_range=8.0, free_range=free).rays(wall_depth(K, dist), (0.0, 0.0, 0.0))
    ahead = np.abs(rays.ends[:, 1]) < 0.2                        # the central columns
    assert ahead.any()
    assert np.all(rays.hit[ahead] == hit)
    assert np.allclose(rays.ends[ahead, 0], min(dist, free), atol=0.15)


def pitched_floor_depth(K, pitch):
    """Depth of an endless flat floor seen by a camera pitched down by `pitch` radians."""
    xn, yn = pixel_grid(K)
    # ray direction (forward 1, down yn) rotated down by pitch: its downward slope grows
    down = (yn * np.cos(pitch) + np.sin(pitch)) / (np.cos(pitch) - yn * np.sin(pitch))
    forward_per_depth = np.cos(pitch) - yn * np.sin(pitch)    # depth is along the optical axis
    t = np.where(down > 0, CAM_Z / np.maximum(down, 1e-9), np.inf)   # forward distance to the floor
    return np.where(down > 0, t / forward_per_depth, np.inf).astype(np.float32)


@pytest.mark.parametrize("pitch_deg", [0.0, 1.6, -1.4])
def test_a_pitched_camera_sees_no_wall_of_floor(pitch_deg):
    # a base resting on one caster pitches 1-2 degrees; with a level model its floor rose
    # into the obstacle band 4-5 m out
    K = Intrinsics.from_fov(64, 48, 80.0)
    depth = pitched_floor_depth(K, np.radians(pitch_deg))
    rays = ColumnRays(K, 0.0, CAM_Z, max_range=8.0, free_range=8.0).rays(depth, (0.0, 0.0, 0.0))
    assert not rays.hit.any()


def test_a_wall_is_still_a_wall_on_a_pitched_camera():
    K = Intrinsics.from_fov(64, 48, 80.0)
    xn, yn = pixel_grid(K)
    depth = np.minimum(pitched_floor_depth(K, np.radians(1.6)), 3.0)   # a wall about 3 m ahead
    rays = ColumnRays(K, 0.0, CAM_Z, max_range=8.0, free_range=6.0).rays(depth, (0.0, 0.0, 0.0))
    ahead = np.abs(rays.ends[:, 1]) < 0.2
    assert np.all(rays.hit[ahead])
