"""The converted (plain-conv) PiDiNet's fused edge map through OpenVINO on the CPU: the torch
module is converted once (`openvino.convert_model`, any batch and image size), compiled with the
latency hint, float32 arithmetic and a fixed thread count, and run by `fused`. Torch keeps
training, bfloat16 and CUDA (perception/pidinet.py)."""
from __future__ import annotations

import functools
import hashlib
import threading
import warnings

import numpy as np
import torch
from torch import nn

EXAMPLE_SIZE = (96, 128)   # traced at the camera's default size; the compiled model takes any size


@functools.cache
def openvino_available() -> bool:
    """Whether the openvino package imports (the `openvino` extra)."""
    try:
        import openvino  # noqa: F401
    except ImportError:
        return False
    return True


@functools.cache
def _core():
    import openvino as ov

    return ov.Core()


class _FusedOnly(nn.Module):
    """forward(x)[-1]: the fused probability map, the only output inference needs."""

    def __init__(self, net: nn.Module):
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)[-1]


def _digest(net: nn.Module) -> str:
    h = hashlib.sha256()
    for name, t in net.state_dict().items():
        h.update(name.encode())
        h.update(t.detach().float().contiguous().numpy().tobytes())
    return h.hexdigest()


_compiled: dict[tuple[str, int], object] = {}   # (weights digest, threads) -> compiled model


def _compile(net: nn.Module, threads: int):
    """Conversion (about 1 s on 2 cores) and compilation (0.2 s), once per process for each set
    of weights and thread count: an episode builds its EdgeDetector anew."""
    key = (_digest(net), threads)
    if key not in _compiled:
        import openvino as ov

        # conversion traces the module with torch.jit, whose deprecation and tracer warnings
        # say nothing about this network (it has no data-dependent control flow)
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = ov.convert_model(_FusedOnly(net).eval(), example_input=torch.zeros(1, 3, *EXAMPLE_SIZE),
                                     input=[ov.PartialShape([-1, 3, -1, -1])])
        _compiled[key] = _core().compile_model(model, "CPU", {
            "PERFORMANCE_HINT": "LATENCY",
            "INFERENCE_NUM_THREADS": threads,
            "INFERENCE_PRECISION_HINT": "f32",   # never bf16/f16 on CPUs that have them: same results as torch
        })
    return _compiled[key]


class OpenVinoEdges:
    """`fused(x)`: the fused edge probability (N,1,H,W) of normalised float32 images x (N,3,H,W),
    as net(x)[-1] of the converted float32 network `net` computes it (within float rounding)."""

    def __init__(self, net: nn.Module, threads: int = 1):
        self.threads = threads
        self._model = _compile(net, threads)
        # an infer request of its own (detectors share the compiled model), one call at a time
        self._request = self._model.create_infer_request()
        self._lock = threading.Lock()

    def fused(self, x: np.ndarray) -> np.ndarray:
        with self._lock:
            self._request.infer({0: np.ascontiguousarray(x, dtype=np.float32)})
            return self._request.get_output_tensor(0).data.copy()
