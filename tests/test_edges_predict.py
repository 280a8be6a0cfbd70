"""`testbed edges predict`: edge maps of image files as the official PiDiNet implementation
saves them (8-bit PNG of 255 x the fused probability, same file name). The official
checkpoints are used when ../shared/pidinet holds them and skipped otherwise."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from testbed.cli.edges_cmd import variant_of_checkpoint
from testbed.perception.pidinet import IMAGENET_MEAN, IMAGENET_STD, load_pidinet, official_edge_map

OFFICIAL_DIR = Path(__file__).resolve().parents[2] / "shared" / "pidinet"
OFFICIAL = {"tiny": "table5_pidinet-tiny.pth", "tiny-l": "table5_pidinet-tiny-l.pth", "full": "table5_pidinet.pth"}


def run(*args):
    return subprocess.run([sys.executable, "-m", "testbed", *args], capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    """A red rectangle on grey, odd-sized (77 x 101), as PNG and as JPEG."""
    d = tmp_path_factory.mktemp("in")
    im = np.full((77, 101, 3), 40, np.uint8)
    im[20:60, 30:80] = (200, 60, 40)
    Image.fromarray(im).save(d / "rect.png")
    Image.fromarray(im).save(d / "photo.jpg", quality=95)
    return d


def _reference(model, path):
    """The official pipeline, step by step: PIL RGB, ToTensor, Normalize, last output, x255 uint8."""
    rgb = np.array(Image.open(path).convert("RGB"))
    x = torch.from_numpy(rgb).permute(2, 0, 1).float() / 255
    x = (x - torch.tensor(IMAGENET_MEAN)[:, None, None]) / torch.tensor(IMAGENET_STD)[:, None, None]
    with torch.no_grad():
        prob = model(x[None])[-1]
    return (torch.squeeze(prob).numpy() * 255).astype(np.uint8)


def test_predict_with_shipped_weights(images, tmp_path):
    r = run("edges", "predict", str(images / "rect.png"), str(images / "photo.jpg"), "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    model = load_pidinet("tiny")
    for name, src in (("rect.png", "rect.png"), ("photo.png", "photo.jpg")):
        out = Image.open(tmp_path / name)
        assert out.mode == "L" and out.size == (101, 77)
        edge = np.asarray(out)
        assert np.array_equal(edge, _reference(model, images / src))
        # the rectangle's outline is an edge, its inside and the background are not
        assert edge[20, 55] > 128 and edge[40, 55] < 64 and edge[5, 5] < 64
    assert np.array_equal(official_edge_map(model, np.asarray(Image.open(images / "rect.png"))),
                          np.asarray(Image.open(tmp_path / "rect.png")))


def test_variant_from_checkpoint_name():
    assert variant_of_checkpoint("x/table5_pidinet-tiny.pth") == "tiny"
    assert variant_of_checkpoint("table5_pidinet-tiny-l.pth") == "tiny-l"
    assert variant_of_checkpoint("table5_pidinet.pth") == "full"
    assert variant_of_checkpoint("table5_pidinet-small.pth") == "small"
    assert variant_of_checkpoint("mine.pt") is None


def test_duplicate_names_are_refused(images, tmp_path):
    (tmp_path / "b").mkdir()
    Image.open(images / "rect.png").save(tmp_path / "b" / "rect.jpg")
    r = run("edges", "predict", str(images / "rect.png"), str(tmp_path / "b" / "rect.jpg"), "--out", str(tmp_path))
    assert r.returncode == 2 and "share a file name" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.skipif(not OFFICIAL_DIR.is_dir(), reason="official checkpoints not present (../shared/pidinet)")
@pytest.mark.parametrize("variant", list(OFFICIAL))
def test_predict_with_official_checkpoint(images, tmp_path, variant):
    ckpt = OFFICIAL_DIR / OFFICIAL[variant]
    r = run("edges", "predict", str(images / "rect.png"), "--checkpoint", str(ckpt), "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr     # variant taken from the file name, loaded strictly
    edge = np.asarray(Image.open(tmp_path / "rect.png"))
    assert np.array_equal(edge, _reference(load_pidinet(variant, ckpt), images / "rect.png"))
    assert edge[20, 55] > 128 and edge[40, 55] < 64


@pytest.mark.skipif(not OFFICIAL_DIR.is_dir(), reason="official checkpoints not present (../shared/pidinet)")
def test_checkpoint_of_another_variant_is_refused(images, tmp_path):
    r = run("edges", "predict", str(images / "rect.png"), "--checkpoint", str(OFFICIAL_DIR / OFFICIAL["full"]),
            "--variant", "tiny", "--out", str(tmp_path))
    assert r.returncode != 0 and "does not load into PiDiNet tiny" in r.stderr and "Traceback" not in r.stderr
