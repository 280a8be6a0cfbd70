"""Edges through OpenVINO: the shipped weights give float32 torch's probabilities within 1e-5,
at the camera's size and another, batched or not; auto picks OpenVINO for float32 only."""
import numpy as np
import pytest

from testbed.config import ConfigError
from testbed.perception import pidinet_openvino
from testbed.perception.pidinet import EdgeDetector, resolve_backend

needs_openvino = pytest.mark.skipif(not pidinet_openvino.openvino_available(), reason="openvino not installed")


def _scenes(n, h, w):
    """Blocks of colour with noise: edges to find and texture to ignore."""
    rng = np.random.default_rng(1)
    img = np.zeros((n, h, w, 3), np.uint8)
    for i in range(n):
        for _ in range(6):
            y0, x0 = rng.integers(0, h - 8), rng.integers(0, w - 8)
            img[i, y0:y0 + rng.integers(8, h // 2), x0:x0 + rng.integers(8, w // 2)] = rng.integers(0, 256, 3)
    return np.clip(img + rng.normal(0, 6, img.shape), 0, 255).astype(np.uint8)


@needs_openvino
def test_openvino_matches_float32_torch_on_the_shipped_weights():
    ov = EdgeDetector("tiny", threads=2, backend="openvino")
    torch_ = EdgeDetector("tiny", threads=1, backend="torch")
    assert (ov.backend, torch_.backend) == ("openvino", "torch")
    for shape in ((6, 96, 128), (1, 96, 128), (2, 64, 80)):
        rgb = _scenes(*shape)
        a, b = ov.predict(rgb), torch_.predict(rgb)
        assert a.shape == b.shape == shape and a.dtype == np.float32
        assert np.abs(a - b).max() < 1e-5
        assert b.max() > 0.5 > b.min()   # the images do hold edges and flat parts


@needs_openvino
def test_auto_takes_openvino_for_float32_only():
    assert resolve_backend("auto", "float32") == "openvino"
    assert resolve_backend("auto", "bfloat16") == "torch"
    with pytest.raises(ConfigError, match="float32 only"):
        resolve_backend("openvino", "bfloat16")


def test_without_openvino_auto_is_torch_and_openvino_is_refused(monkeypatch):
    monkeypatch.setattr(pidinet_openvino, "openvino_available", lambda: False)
    assert resolve_backend("auto", "float32") == "torch"
    with pytest.raises(ConfigError, match="not installed"):
        resolve_backend("openvino", "float32")


@needs_openvino
def test_frames_started_in_the_background_give_the_batch_bits():
    """The episode starts each robot's edges as its frame is observed: the probabilities are
    bit for bit the whole batch's, in the frames' order, frames not started included."""
    from types import SimpleNamespace

    from testbed import config
    from testbed.perception.edge_frontends import PidinetEdges

    frames = [SimpleNamespace(seen=SimpleNamespace(rgb=img)) for img in _scenes(5, 96, 128)]
    overlapped = PidinetEdges(config.load("small"), None)
    batched = PidinetEdges(config.load("small", overrides=["perception.edge_overlap=false"]), None)
    assert overlapped.overlap and not batched.overlap
    for f in frames[:3]:
        overlapped.start(f)
    got = overlapped.predict(frames)
    want = batched.predict(frames)
    assert all(np.array_equal(a, b) for a, b in zip(got, want))
    assert not any(np.array_equal(got[0], g) for g in got[1:])   # the frames' own maps, in order
    assert overlapped.predict(frames[3:]) and not overlapped._started   # nothing left over


def test_cuda_without_a_device_is_refused_in_one_line(monkeypatch):
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ConfigError, match="no CUDA device"):
        resolve_backend("cuda", "float32")
    assert resolve_backend("auto", "float32") in ("openvino", "torch")   # auto never picks the GPU


def test_cpu_detectors_say_they_run_on_the_cpu():
    assert str(EdgeDetector("tiny", backend="torch").device) == "cpu"


@pytest.mark.skipif(not __import__("torch").cuda.is_available(), reason="no CUDA device")
def test_cuda_matches_float32_torch_on_the_cpu():
    gpu, cpu = EdgeDetector("tiny", backend="cuda"), EdgeDetector("tiny", threads=1, backend="torch")
    assert (gpu.backend, str(gpu.device)) == ("cuda", "cuda")
    rgb = _scenes(6, 96, 128)
    assert np.abs(gpu.predict(rgb) - cpu.predict(rgb)).max() < 1e-5
