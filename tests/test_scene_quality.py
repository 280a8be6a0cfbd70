"""Scene quality metrics on hand-made cases."""
import numpy as np
import pytest

from testbed.config import Box
from testbed.scoring.quality import (_outline_points, anchor_error_m, duplicate_entities, duplicate_pursuits,
                                   edge_iou, fitted_errors, object_error_m, obstacle_boxes,
                                   true_outline)
from testbed.sim.layout import Layout, box_rect
from testbed.types import Entity, Status


@pytest.fixture
def layout():
    boxes = [Box(x=5.0, y=5.0, sx=2.0, sy=1.0, height=1.5, kind="shelf")]
    return Layout(size=(10.0, 8.0), depot=(0.5, 0.5, 1.5, 1.5), boxes=boxes,
                  footprints=[box_rect(b) for b in boxes], targets=[(2.0, 6.0, "red"), (8.0, 2.0, "blue")])


def ent(eid, label, x, y, status=Status.UNASSIGNED):
    return Entity(eid, label, x, y, 0.1, 0.0, 0.1, status)


def test_obstacle_boxes_have_walls(layout):
    B = obstacle_boxes(layout, wall_height=2.5)
    assert len(B) == 5
    np.testing.assert_allclose(B[0], [4.0, 4.5, 0.0, 6.0, 5.5, 1.5])


def test_anchor_error(layout):
    on_surfaces = np.array([[0.0, 3.0, 1.0],      # west wall
                            [10.0, 3.0, 2.0],     # east wall
                            [5.0, 4.5, 0.7],      # shelf face
                            [5.0, 5.0, 1.5]])     # shelf top
    assert anchor_error_m(on_surfaces, layout) == pytest.approx(0.0, abs=1e-12)
    off = on_surfaces + [0.3, 0.0, 0.0]           # 0.3, 0.3 (inside the wall), 0, 0
    assert anchor_error_m(off, layout) == pytest.approx(0.15)
    assert anchor_error_m(np.array([[3.0, 5.0, 0.5]]), layout) == pytest.approx(1.0)  # 1 m from the shelf
    assert np.isnan(anchor_error_m(np.zeros((0, 3)), layout))


def test_object_error_and_duplicates(layout):
    t = layout.targets
    ents = [ent(1, "red", 2.3, 6.4), ent(2, "red", 2.0, 6.1),      # the red target held twice
            ent(3, "blue", 8.0, 2.2),
            ent(4, "blue", 2.0, 6.0),                                # wrong label: a false positive
            ent(5, "blue", 8.0, 2.0, Status.DELIVERED)]              # not scored
    assert object_error_m(ents, t) == pytest.approx(0.2)             # median of 0.5, 0.1, 0.2
    assert duplicate_entities(ents, t, gate=1.5) == 1
    assert duplicate_entities(ents[:1] + ents[2:], t, gate=1.5) == 0
    assert duplicate_entities(ents, t, gate=0.3) == 0                # the 0.5 m one is out of the gate
    assert np.isnan(object_error_m([], t))


def test_edge_iou(layout):
    cell = 0.05
    truth = _outline_points(true_outline(layout), cell)
    ij = np.unique(np.floor(truth / cell).astype(int), axis=0)
    exact = (ij + 0.5) * cell
    assert edge_iou(exact, layout, cell) == pytest.approx(1.0)
    assert edge_iou(exact + [cell, 0.0], layout, cell) > 0.7        # one cell off: mostly counted
    assert edge_iou(exact[: len(exact) // 2], layout, cell) < 0.75   # half the outline
    assert edge_iou(np.zeros((0, 2)), layout, cell) == 0.0
    assert edge_iou(exact + [1.0, 1.0], layout, cell) < 0.2          # far off


def test_duplicate_pursuits():
    cols = {"step":         [0, 0, 0, 1, 1, 1, 2, 2, 2],
            "robot":        [0, 1, 2, 0, 1, 2, 0, 1, 2],
            "state":        ["fetch", "fetch", "explore", "fetch", "fetch", "fetch", "fetch", "carry", "fetch"],
            "target_truth": [3, 3, 3, 1, 1, 1, 4, 4, -1]}
    # step 0: robots 0 and 1 on target 3 (robot 2 explores); step 1: three on target 1; step 2: none
    assert duplicate_pursuits(cols) == 2
    assert duplicate_pursuits({"step": [], "state": [], "target_truth": []}) == 0


def _surface_samples(layout):
    """Points on the walls and on the shelf's faces, 0.1 m apart, at two heights."""
    out = []
    for x in np.arange(0.0, 10.01, 0.1):
        out += [(x, 0.0), (x, 8.0)]
    for y in np.arange(0.0, 8.01, 0.1):
        out += [(0.0, y), (10.0, y)]
    for x in np.arange(4.0, 6.01, 0.1):
        out += [(x, 4.5), (x, 5.5)]
    for y in np.arange(4.5, 5.51, 0.1):
        out += [(4.0, y), (6.0, y)]
    xy = np.array(out)
    return np.vstack([np.column_stack([xy, np.full(len(xy), z)]) for z in (0.5, 1.2)])


def test_fitted_errors_remove_a_common_offset_but_not_disagreement(layout):
    P = _surface_samples(layout)
    th, d = 0.04, np.array([0.35, -0.25])
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    drifted = P.copy()
    drifted[:, :2] = (P[:, :2] - 5.0) @ R.T + 5.0 + d          # one frame, drifted as a whole
    red = ent(1, "red", *((np.array([2.0, 6.0]) - 5.0) @ R.T + 5.0 + d))
    assert anchor_error_m(drifted, layout) > 0.1
    f = fitted_errors(drifted, [red], layout.targets, layout)
    assert f["anchor_error_fitted_m"] < 0.02 and f["object_error_fitted_m"] < 0.05
    # half the scene from a teammate whose frame is off by another 0.4 m each way: the fit cannot
    # lay both halves onto the truth
    half = drifted.copy()
    half[::2, :2] += 0.4
    assert fitted_errors(half, [red], layout.targets, layout)["anchor_error_fitted_m"] > 0.1


def test_a_phantom_of_a_carried_box_is_a_duplicate_and_its_pursuit_a_phantom_pursuit(layout):
    from testbed.scoring.quality import phantom_pursuit

    t = layout.targets
    ents = [ent(1, "red", 2.0, 6.0, Status.CARRIED),                 # the carrier's own entity
            ent(2, "red", 6.1, 4.0),                                 # a teammate's phantom, on the carrier
            ent(3, "blue", 8.0, 2.0)]
    carried = [(6.0, 4.2, "red")]                                    # where the red box rides now
    assert duplicate_entities(ents, t) == 0
    assert duplicate_entities(ents, t, carried=carried) == 1
    assert duplicate_entities(ents[:1] + ents[2:], t, carried=carried) == 0
    on_floor = np.array([False, True])
    assert phantom_pursuit("fetch", -1, on_floor) and phantom_pursuit("fetch", 0, on_floor)
    assert not phantom_pursuit("fetch", 1, on_floor) and not phantom_pursuit("carry", 0, on_floor)
