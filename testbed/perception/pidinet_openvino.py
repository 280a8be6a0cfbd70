"""The converted (plain-conv) PiDiNet's fused edge map through OpenVINO on the CPU: the torch
module is converted once per image size (`openvino.convert_model`, dynamic batch), compiled
with the latency hint, float32 arithmetic and a fixed thread count, and run by `fused`. Torch
keeps training, bfloat16 and CUDA (perception/pidinet.py)."""
from __future__ import annotations

import functools
import warnings

import numpy as np
import torch
from torch import nn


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


class OpenVinoEdges:
    """`fused(x)`: the fused edge probability (N,1,H,W) of normalised float32 images x (N,3,H,W),
    as net(x)[-1] of the converted float32 network `net` computes it (within float rounding)."""

    def __init__(self, net: nn.Module, threads: int = 1):
        self.net = _FusedOnly(net).eval()
        self.threads = threads
        self._compiled: dict[tuple[int, int], object] = {}   # (H, W) -> compiled model

    def _compile(self, height: int, width: int):
        import openvino as ov

        example = torch.zeros(1, 3, height, width)
        # conversion traces the module with torch.jit, whose deprecation and tracer warnings
        # say nothing about this network (it has no data-dependent control flow)
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = ov.convert_model(self.net, example_input=example,
                                     input=[ov.PartialShape([-1, 3, height, width])])
        return _core().compile_model(model, "CPU", {
            "PERFORMANCE_HINT": "LATENCY",
            "INFERENCE_NUM_THREADS": self.threads,
            "INFERENCE_PRECISION_HINT": "f32",   # never bf16/f16 on CPUs that have them: same results as torch
        })

    def fused(self, x: np.ndarray) -> np.ndarray:
        size = (x.shape[2], x.shape[3])
        if size not in self._compiled:
            self._compiled[size] = self._compile(*size)
        compiled = self._compiled[size]
        return compiled(np.ascontiguousarray(x, dtype=np.float32))[compiled.output(0)]
