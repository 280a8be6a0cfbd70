"""A known box that a frame should show and does not is gone after a few frames in a row:
the second report of one box from a drifted frame stops being a duplicate. A box hidden
behind an obstacle, or out of view, is not judged."""
import numpy as np

from testbed import config
from testbed.agent import MISS_LIMIT, Agent, Knowledge
from testbed.coordination.grid import OccupancyGrid
from testbed.perception.detection import Detection
from testbed.perception.mapping import ColumnRays
from testbed.scene.objects import ObjectTable
from testbed.sensors.camera_model import Intrinsics, pixel_grid

CAM_Z = 0.4


def depth_image(K, wall_m=None):
    """A flat floor, and a wall across the view `wall_m` ahead when given."""
    xn, yn = pixel_grid(K)
    floor = np.where(yn > 0, CAM_Z / np.maximum(yn, 1e-9), np.inf)
    return np.minimum(floor, np.inf if wall_m is None else wall_m).astype(np.float32)


def agent_with_twins():
    cfg = config.load("small")
    K = Intrinsics.from_fov(64, 48, 80.0)
    grid = OccupancyGrid(cfg.world.size, cfg.coordination.grid_cell_m)
    objs = ObjectTable(0, 1.0)
    real, _ = objs.observe("red", (6.0, 4.0, 0.1), 0.05, 0.0)       # where the box is
    twin = objs.merge(objs.entities[real.id].__class__(              # a teammate's drifted copy
        (1 << 16) | 0, "red", 6.0, 5.4, 0.1, 0.0, 0.05))
    assert twin.id != real.id
    rays = ColumnRays(K, 0.0, CAM_Z, max_range=8.0)
    a = Agent(0, cfg, Knowledge(grid, objs, {}), rays=rays, depot=cfg.world.depot)
    a.pose = (4.0, 4.5, 0.0)
    return a, real, twin, K


def seen_box():
    return [Detection("red", np.array([6.0, 4.0, 0.1]), 0.05, 30)]


def test_a_twin_in_view_and_unseen_goes_and_is_announced():
    a, real, twin, K = agent_with_twins()
    for k in range(MISS_LIMIT):
        assert twin.id not in a.know.objects.gone
        a.on_frame(depth_image(K), seen_box(), t=float(k))
    objs = a.know.objects
    assert twin.id in objs.gone and real.id not in objs.gone
    assert f"gone:{twin.id}" in a.events
    assert twin.id in a.take_status_news()            # the team is told it is absent


def test_a_hidden_twin_is_not_judged():
    a, real, twin, K = agent_with_twins()
    for k in range(2 * MISS_LIMIT):
        a.on_frame(depth_image(K, wall_m=1.0), [], t=float(k))   # a wall 1 m ahead hides both
    assert not a.know.objects.gone


def test_misses_count_only_in_frames_in_a_row():
    a, real, twin, K = agent_with_twins()
    for k in range(3 * MISS_LIMIT):
        blank = k % 2 == 0
        a.pose = (4.0, 4.5, 0.0) if blank else (4.0, 4.5, np.pi)   # looking away every other frame
        a.on_frame(depth_image(K), seen_box() if blank else [], t=float(k))
    assert twin.id not in a.know.objects.gone


def test_an_absent_report_marks_only_that_entity():
    objs = ObjectTable(0, 1.0)
    real, _ = objs.observe("red", (6.0, 4.0, 0.1), 0.05, 0.0)
    news = real.__class__((1 << 16) | 3, "red", 6.0, 4.3, 0.1, 0.0, 0.3)   # within the gate
    objs.mark_absent(news)
    assert news.id in objs.gone and real.id not in objs.gone
    assert objs.get(real.id) is not objs.get(news.id)


def test_a_doubted_heading_neither_places_boxes_nor_judges_them():
    a, real, twin, K = agent_with_twins()
    a.cov = np.diag([0.01, 0.01, 0.3 ** 2])      # the Manhattan heading just found it off
    far = [Detection("red", np.array([9.0, 1.0, 0.1]), 0.05, 30)]   # 6 m away: 1.8 m of doubt
    for k in range(2 * MISS_LIMIT):
        a.on_frame(depth_image(K), far, t=float(k))
    objs = a.know.objects
    assert not objs.gone and len(objs.entities) == 2 and not a.events
    a.cov = np.diag([0.01, 0.01, 0.02 ** 2])     # confirmed again: the same sighting is a box
    a.on_frame(depth_image(K), far, t=10.0)
    assert len(objs.entities) == 3
