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
