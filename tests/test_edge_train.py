"""Procedural textures, simulated edge data, PiDiNet training and the shipped weights."""
import cv2
import numpy as np
import pybullet as p
import pytest

from testbed.edge_training import data as edge_data, train as edge_train
from testbed.edge_training.evaluate import canny_best, ods_ois
from testbed.perception import pidinet
from testbed.sim import textures


def test_textures_deterministic_and_dull():
    for kind in textures.KINDS:
        for v in range(textures.VARIANTS):
            img = textures.make_texture(kind, v)
            assert img.shape == (textures.SIZE, textures.SIZE, 3) and img.dtype == np.uint8
            assert np.array_equal(img, textures.make_texture(kind, v))
            sat = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)[..., 1] / 255.0
            # the colour detector needs saturation >= 0.5 for a target colour
            assert sat.max() < 0.5, (kind, v)


def _distinct_colours(textured: bool) -> tuple[int, int]:
    """Distinct colours on a shelf and on the floor, rendered in the small world."""
    from testbed import config
    from testbed.sensors.camera import RgbdCamera
    from testbed.sim import layout as layout_mod
    from testbed.sim.world import SimWorld

    cfg = config.load("small", overrides=[f"world.textures={textured}"])
    layout = layout_mod.generate(cfg.world, 1, np.random.default_rng(0))
    world = SimWorld(cfg.world, layout, 120.0)
    try:
        shelf = next(b for b in layout.boxes if b.kind == "shelf")
        body = world.static_ids[5 + layout.boxes.index(shelf)]   # after the floor and 4 walls
        cam = RgbdCamera(cfg.sensors.camera, world.client)
        eye = np.array([shelf.x, shelf.y - shelf.sy / 2 - 1.5, 0.4])
        R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])   # facing +y
        f = cam.render(eye, R, 0.0)
        counts = []
        for b in (body, world.floor):
            px = f.rgb[f.seg == b]
            assert len(px) > 200
            counts.append(len(np.unique(px, axis=0)))
        return tuple(counts)
    finally:
        world.close()


def test_textured_world_renders_more_colours_than_flat():
    flat, textured = _distinct_colours(False), _distinct_colours(True)
    assert textured[0] > 3 * flat[0] and textured[0] >= 20     # the shelf
    assert textured[1] > 3 * flat[1] and textured[1] >= 20     # the floor


def test_textured_box_loads_in_a_client():
    c = p.connect(p.DIRECT)
    try:
        vis = textures.box_visual(c, (0, 0, 0.5), (1.0, 0.5, 0.5), "pallet")
        body = p.createMultiBody(0, -1, vis, physicsClientId=c)
        tex = textures.load_texture("pallet", 0, c)
        assert tex >= 0
        p.changeVisualShape(body, -1, textureUniqueId=tex, physicsClientId=c)
    finally:
        p.disconnect(c)


def test_edge_data_deterministic_with_edges():
    rgb, gt = edge_data.generate(4, seed=7)
    rgb2, gt2 = edge_data.generate(4, seed=7)
    w, h = edge_data.DEFAULT_SIZE
    assert rgb.shape == (4, h, w, 3) and rgb.dtype == np.uint8
    assert gt.shape == (4, h, w) and gt.dtype == bool
    assert np.array_equal(rgb, rgb2) and np.array_equal(gt, gt2)
    assert (gt.mean(axis=(1, 2)) > 0.002).all()          # every view has some edges
    assert not np.array_equal(rgb, edge_data.generate(4, seed=8)[0])


def test_training_steps_lower_the_loss():
    import torch

    from testbed.perception.pidinet import pidinet_loss

    rgb, gt = edge_data.generate(2, seed=3)
    rgb, gt = rgb[:, :48, :64], gt[:, :48, :64].astype(np.float32)
    torch.set_num_threads(1)
    model = edge_train.new_model(0)
    opt = edge_train.new_optimizer(model, lr=0.002)

    def batch_loss():
        with torch.no_grad():
            x = edge_train._normalise(torch.from_numpy(np.ascontiguousarray(rgb)))
            y = torch.from_numpy(gt)[:, None]
            return float(pidinet_loss(model(x), y, ignore=edge_train._ignore_ring(y)))

    before = batch_loss()
    losses = [edge_train.train_step(model, opt, rgb, gt) for _ in range(8)]
    assert np.isfinite(losses).all()
    assert batch_loss() < 0.9 * before


def test_augment_keeps_image_and_truth_aligned():
    rng = np.random.default_rng(0)
    gt = np.zeros((3, 20, 30), bool)
    gt[:, 5, 7] = True
    rgb = np.zeros((3, 20, 30, 3), np.uint8)
    rgb[:, 5, 7] = 255
    r, g = edge_train.augment(rgb, gt, (16, 24), rng)
    assert r.shape == (3, 16, 24, 3) and g.shape == (3, 16, 24)
    assert np.array_equal(r[..., 0] == 255, g > 0)


def test_shipped_weights_beat_canny():
    from testbed.perception.pidinet import EdgeDetector

    path = edge_train.DEFAULT_OUT
    assert path.is_file() and path.with_suffix(".json").is_file()
    assert path.stat().st_size < 600_000
    detector = EdgeDetector("tiny", threads=1)      # the shipped file, loaded strictly
    rgb, gt = edge_data.generate(6, seed=edge_train.EVAL_SEED + 1)   # never trained on
    ours = ods_ois(list(detector.predict(rgb)), list(gt), thresholds=19)
    canny = canny_best(rgb, list(gt), highs=(100, 150, 200, 250), low_ratios=(0.5,))
    assert ours["ods"] > canny["ods"] + 0.05, (ours, canny)


@pytest.mark.parametrize("args", [["train", "--help"], ["eval", "--help"]])
def test_cli_help(args):
    from click.testing import CliRunner

    from testbed.cli.edges_cmd import edges

    result = CliRunner().invoke(edges, args)
    assert result.exit_code == 0 and "--images" in result.output


@pytest.mark.skipif(not pidinet.bfloat16_available(), reason="this CPU cannot run oneDNN bfloat16 convolutions")
def test_eval_scores_in_the_chosen_precision(monkeypatch, tmp_path):
    monkeypatch.setenv("TESTBED_CACHE", str(tmp_path))   # held-out images cached here
    logged = []
    scores = edge_train.evaluate(n_images=3, official=edge_train.official_default(), precision="bfloat16",
                                 threads=1, log=logged.append)
    assert any("networks in bfloat16" in line for line in logged)
    assert scores["ours"]["ods"] > scores["canny"]["ods"]
