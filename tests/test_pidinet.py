import math
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from testbed.perception import pidinet
from testbed.perception.pidinet import (
    EdgeDetector,
    MissingWeightsError,
    PDConv,
    build_pidinet,
    fused_edges,
    load_official,
    pidinet_loss,
)

OFFICIAL_DIR = Path(__file__).resolve().parents[2] / "shared" / "pidinet"
OFFICIAL = {
    "tiny": "table5_pidinet-tiny.pth",
    "tiny-l": "table5_pidinet-tiny-l.pth",
    "full": "table5_pidinet.pth",
}

# 3x3 neighbours as (dy, dx), row-major; the ring in clockwise order starting top-left.
OFFSETS = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
CLOCKWISE = [0, 1, 2, 5, 8, 7, 6, 3]


def _shift(x, dy, dx, pad=2):
    """x[..., i+dy, j+dx] with zero padding."""
    h, w = x.shape[-2:]
    xp = F.pad(x, (pad, pad, pad, pad))
    return xp[..., pad + dy: pad + dy + h, pad + dx: pad + dx + w]


def _apply(w_k, image, groups):
    """Contribution of one kernel tap w_k (out, in/groups) applied to an image."""
    if groups == 1:
        return torch.einsum("oi,nihw->nohw", w_k, image)
    return w_k[:, 0].view(1, -1, 1, 1) * image


def _pixel_difference(pdc, x, w, groups):
    """The PDC computed straight from its definition as sums of weighted differences."""
    y = 0
    if pdc == "cv":
        for k, (dy, dx) in enumerate(OFFSETS):
            y = y + _apply(w[:, :, k // 3, k % 3], _shift(x, dy, dx), groups)
    elif pdc == "cd":  # neighbour minus centre
        for k, (dy, dx) in enumerate(OFFSETS):
            y = y + _apply(w[:, :, k // 3, k % 3], _shift(x, dy, dx) - x, groups)
    elif pdc == "ad":  # neighbour minus its clockwise successor on the ring
        for j, nxt in zip(CLOCKWISE, CLOCKWISE[1:] + CLOCKWISE[:1]):
            diff = _shift(x, *OFFSETS[j]) - _shift(x, *OFFSETS[nxt])
            y = y + _apply(w[:, :, j // 3, j % 3], diff, groups)
    elif pdc == "rd":  # pixel at distance 2 minus pixel at distance 1, per direction
        directions = [o for o in OFFSETS if o != (0, 0)]
        for k, (dy, dx) in enumerate(directions, 1):  # flat weights 1..8
            diff = _shift(x, 2 * dy, 2 * dx) - _shift(x, dy, dx)
            y = y + _apply(w[:, :, k // 3, k % 3], diff, groups)
    return y


@pytest.mark.parametrize("pdc", ["cd", "ad", "rd", "cv"])
@pytest.mark.parametrize("cin,cout,groups", [(3, 5, 1), (6, 6, 6)])
def test_pdc_and_plain_conv_match_definition(pdc, cin, cout, groups):
    torch.manual_seed(0)
    conv = PDConv(pdc, cin, cout, groups=groups)
    x = torch.randn(2, cin, 17, 13)
    with torch.no_grad():
        y_pdc = conv(x)
        plain = conv.to_plain()
        y_plain = plain(x)
        y_def = _pixel_difference(pdc, x, conv.weight, groups)
    assert plain.kernel_size == ((5, 5) if pdc == "rd" else (3, 3))
    torch.testing.assert_close(y_pdc, y_def, atol=1e-5, rtol=0)
    torch.testing.assert_close(y_plain, y_pdc, atol=1e-5, rtol=0)


def test_unknown_types_rejected():
    with pytest.raises(ValueError):
        PDConv("xx", 3, 3)
    with pytest.raises(ValueError):
        build_pidinet("huge")


@pytest.mark.parametrize("variant", sorted(pidinet.VARIANTS))
def test_converted_model_matches(variant):
    torch.manual_seed(1)
    model = build_pidinet(variant).eval()
    plain = model.convert()
    assert not any(isinstance(m, PDConv) for m in plain.modules())
    x = torch.randn(2, 3, 64, 48)
    with torch.no_grad():
        outputs, plain_outputs = model(x), plain(x)
    assert len(outputs) == 5
    for a, b in zip(outputs, plain_outputs):
        assert a.shape == (2, 1, 64, 48)
        torch.testing.assert_close(b, a, atol=1e-5, rtol=0)


@pytest.mark.parametrize("variant,count", [("tiny", 84_477), ("tiny-l", 73_369),
                                           ("full", 710_149)])
def test_parameter_counts(variant, count):
    assert sum(p.numel() for p in build_pidinet(variant).parameters()) == count



@pytest.mark.parametrize("onednn", [True, False])
@pytest.mark.parametrize("variant", sorted(pidinet.VARIANTS))
def test_fast_path_matches_forward(variant, onednn, monkeypatch):
    """fused_edges (oneDNN post-ops, in-place sums, the attention folded into the head) gives
    the unconverted model's fused output, in either memory format, with or without oneDNN."""
    if onednn and not pidinet.ONEDNN:
        pytest.skip("torch built without oneDNN")
    monkeypatch.setattr(pidinet, "ONEDNN", onednn)
    torch.manual_seed(5)
    model = build_pidinet(variant).eval()
    x = torch.randn(2, 3, 64, 48)
    with torch.inference_mode():
        expected = model(x)[-1]
        for fmt in (torch.contiguous_format, torch.channels_last):
            plain = model.convert().to(memory_format=fmt)
            got = fused_edges(plain, x.contiguous(memory_format=fmt))
            assert got.shape == (2, 1, 64, 48)
            torch.testing.assert_close(got, expected, atol=1e-5, rtol=0)
        torch.testing.assert_close(model(x)[-1], expected, atol=0, rtol=0)  # input left as it was
        with pytest.raises(ValueError, match="convert"):
            fused_edges(model, x)


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_edge_detector_chunks_and_workers_agree(threads, monkeypatch):
    """Torch: images split into passes (CHUNK_PIXELS) and across worker threads give the same maps."""
    monkeypatch.setattr(pidinet, "CHUNK_PIXELS", 2 * 24 * 20)   # two images per pass
    torch.manual_seed(6)
    model = build_pidinet("tiny").eval()
    rgb = np.random.default_rng(1).integers(0, 256, (5, 24, 20, 3), dtype=np.uint8)
    edges = EdgeDetector("tiny", weights=model.state_dict(), threads=threads, backend="torch").predict(rgb)
    assert torch.get_num_threads() == threads   # the workers' single thread did not leak out
    whole = EdgeDetector("tiny", weights=model.state_dict(), threads=1, backend="torch")
    monkeypatch.setattr(pidinet, "CHUNK_PIXELS", 10 ** 9)        # the whole batch at once
    np.testing.assert_allclose(edges, whole.predict(rgb), atol=1e-6)

def _step_image(size=64):
    img = np.full((1, size, size, 3), 40, np.uint8)
    img[:, :, size // 2:] = 210
    return img


@pytest.mark.parametrize("variant", sorted(OFFICIAL))
def test_official_checkpoints_load_and_detect_step_edge(variant):
    path = OFFICIAL_DIR / OFFICIAL[variant]
    if not path.is_file():
        pytest.skip(f"official checkpoint {path} not available")
    load_official(path, variant)  # strict=True inside
    edges = EdgeDetector(variant, weights=path).predict(_step_image())[0]
    assert edges.dtype == np.float32 and edges.shape == (64, 64)
    assert edges.min() >= 0 and edges.max() <= 1
    interior = slice(8, 56)
    step = edges[interior, 30:34].mean()
    flat = np.r_[edges[interior, 8:24].ravel(), edges[interior, 40:56].ravel()]
    assert step > 0.5 and flat.mean() < 0.1


def test_edge_detector_matches_model_and_batches():
    torch.manual_seed(2)
    model = build_pidinet("tiny").eval()
    detector = EdgeDetector("tiny", weights=model.state_dict(), threads=2)
    rgb = np.random.default_rng(0).integers(0, 256, (3, 32, 40, 3), dtype=np.uint8)
    edges = detector.predict(rgb)
    assert edges.dtype == np.float32 and edges.shape == (3, 32, 40)
    mean = torch.tensor(pidinet.IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(pidinet.IMAGENET_STD).view(1, 3, 1, 1)
    x = (torch.from_numpy(rgb).permute(0, 3, 1, 2).float() / 255 - mean) / std
    with torch.no_grad():
        expected = model(x)[-1][:, 0].numpy()
    np.testing.assert_allclose(edges, expected, atol=1e-5)
    np.testing.assert_allclose(detector.predict(rgb[1:2])[0], edges[1], atol=1e-5)
    with pytest.raises(ValueError):
        detector.predict(rgb.astype(np.float32))


needs_bfloat16 = pytest.mark.skipif(not pidinet.bfloat16_available(),
                                    reason="this CPU cannot run oneDNN bfloat16 convolutions")


@needs_bfloat16
def test_bfloat16_edges_are_close_to_float32():
    """bfloat16 keeps 8 bits of mantissa: on the shipped weights and a real-looking render the
    probabilities move by about 0.01, and the edge pixels (0.5 threshold) nearly all agree."""
    rgb = np.repeat(np.repeat(_step_image(32), 2, axis=1), 2, axis=2)
    rgb[:, 10:20, 5:50] = 120
    f32 = EdgeDetector("tiny", precision="float32").predict(rgb)
    bf16 = EdgeDetector("tiny", precision="bfloat16")
    assert bf16.precision == "bfloat16" and bf16.dtype == torch.bfloat16
    got = bf16.predict(rgb)
    assert got.dtype == np.float32 and got.shape == f32.shape
    assert np.abs(got - f32).max() < 0.05
    assert np.mean((got > 0.5) != (f32 > 0.5)) < 0.01


def test_precision_names():
    assert EdgeDetector("tiny", precision="auto").precision in ("float32", "bfloat16")
    with pytest.raises(ValueError, match="precision"):
        EdgeDetector("tiny", precision="half")


def test_without_bfloat16_auto_runs_float32_and_bfloat16_is_refused(monkeypatch, capsys, tmp_path):
    """On a CPU without bfloat16 convolutions (no AVX512, no AVX-NE-CONVERT): auto says once that
    it runs float32; an explicit bfloat16 is one line and exit 2, before the run folder exists."""
    from testbed.cli.main import main
    from testbed.config import ConfigError

    monkeypatch.setattr(pidinet, "bfloat16_available", lambda: False)
    monkeypatch.setattr(pidinet, "_said_auto", False)
    assert pidinet.resolve_precision("auto") == "float32"
    assert pidinet.resolve_precision("auto") == "float32"
    assert capsys.readouterr().err.count("runs float32") == 1
    with pytest.raises(ConfigError, match="bfloat16"):
        EdgeDetector("tiny", precision="bfloat16")
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as ex:
        main(["run", "small", "--set", "perception.edge_precision=bfloat16", "--out", str(out)])
    assert ex.value.code == 2 and not out.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bfloat16" in err[0]


def test_missing_shipped_weights(monkeypatch):
    monkeypatch.setattr(pidinet, "shipped_weights_name", lambda variant: "absent.pt")
    with pytest.raises(MissingWeightsError, match="absent.pt") as err:
        EdgeDetector("tiny")
    assert isinstance(err.value, FileNotFoundError)


def test_loss_weights_by_hand():
    target = torch.tensor([1.0, 0.0, 0.0, 0.5]).view(1, 1, 2, 2)
    outputs = [torch.full((1, 1, 2, 2), 0.5) for _ in range(5)]
    # N+ = 1, N- = 2, N = 3; the 0.5 pixel is uncertain
    expected = 5 * math.log(2) * (2 / 3 + 2 * 1.1 * 1 / 3)
    assert pidinet_loss(outputs, target).item() == pytest.approx(expected, rel=1e-6)
    assert pidinet_loss(outputs, target.view(1, 2, 2)).item() == pytest.approx(expected, rel=1e-6)


def test_loss_ignores_uncertain_pixels():
    torch.manual_seed(3)
    target = (torch.rand(2, 1, 16, 16) > 0.8).float()
    target[:, :, :4] = 0.3  # uncertain by value
    ignore = torch.zeros_like(target, dtype=torch.bool)
    ignore[:, :, -4:] = True  # uncertain by mask
    uncertain = (target == 0.3) | ignore
    logits = torch.randn(5, 2, 1, 16, 16, requires_grad=True)
    loss = pidinet_loss(list(torch.sigmoid(logits)), target, ignore=ignore)
    loss.backward()
    assert loss.item() > 0
    grad = logits.grad.abs()
    assert torch.all(grad[:, uncertain] == 0)
    assert torch.all(grad[:, ~uncertain] > 0)


def test_training_step_gives_finite_gradients():
    torch.manual_seed(4)
    model = build_pidinet("tiny").train()
    target = (torch.rand(2, 1, 32, 32) > 0.9).float()
    loss = pidinet_loss(model(torch.randn(2, 3, 32, 32)), target)
    loss.backward()
    grads = [p.grad for p in model.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert model.block1_1.conv1.weight.grad.abs().sum() > 0
