"""PiDiNet edge detector (Su et al., "Pixel Difference Networks for Efficient Edge
Detection", ICCV 2021), written from the paper.

Training uses pixel-difference convolutions (PDC); `PiDiNet.convert()` folds every PDC into
the equivalent plain convolution for inference. Module and parameter names follow the
official checkpoints, so their state_dicts (minus the "module." prefix) load with
strict=True.
"""
from __future__ import annotations

import copy
import functools
import sys
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from importlib.resources import as_file, files
from os import PathLike

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

PDC_TYPES = ("cd", "ad", "rd", "cv")
# "carv4": PDC type of layer0 (the initial conv) and of layers 1..15 (the blocks, in order).
CARV4 = PDC_TYPES * 4
STAGE_BLOCKS = (3, 4, 4, 4)
# variant: (C, CDCM width or None, CSAM)
VARIANTS = {
    "tiny": (20, 8, True),
    "tiny-l": (20, None, False),
    "small": (30, 12, True),
    "small-l": (30, None, False),
    "full": (60, 24, True),
    "full-l": (60, None, False),
}
CDCM_DILATIONS = (5, 7, 9, 11)
# ad: kernel w - w[AD_PERM] (row-major 3x3 indices), i.e. each weight multiplies the
# difference between a pixel and its clockwise neighbour.
AD_PERM = [3, 0, 1, 6, 4, 2, 7, 8, 5]
# rd: flat 5x5 positions of the outer and inner ring, one pair per direction.
RD_OUTER = [0, 2, 4, 10, 14, 20, 22, 24]
RD_INNER = [6, 7, 8, 11, 13, 16, 17, 18]
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def plain_kernel(pdc: str, w: torch.Tensor) -> torch.Tensor:
    """Kernel of the plain conv equal to PDC type `pdc` with 3x3 weights `w`."""
    if pdc == "cv":
        return w
    if pdc == "cd":  # sum_k w_k (x_k - x_centre): the centre tap takes minus the kernel sum
        k = w.clone()
        k[:, :, 1, 1] -= w.sum((2, 3))
        return k
    flat = w.flatten(2)
    if pdc == "ad":
        return (flat - flat[:, :, AD_PERM]).view_as(w)
    if pdc == "rd":
        # Flat weights 1..8 give the 8 directions; weight 0 is unused (it is exactly zero
        # in the official checkpoints, which decayed it for lack of gradient).
        k = flat.new_zeros(*flat.shape[:2], 25)
        k[:, :, RD_OUTER] = flat[:, :, 1:]
        k[:, :, RD_INNER] = -flat[:, :, 1:]
        return k.view(*w.shape[:2], 5, 5)
    raise ValueError(f"unknown PDC type {pdc!r}")


class PDConv(nn.Conv2d):
    """3x3 pixel-difference convolution (no bias) of type cd, ad, rd or cv (vanilla)."""

    def __init__(self, pdc: str, in_channels: int, out_channels: int, groups: int = 1):
        super().__init__(in_channels, out_channels, 3, padding=1, groups=groups, bias=False)
        if pdc not in PDC_TYPES:
            raise ValueError(f"unknown PDC type {pdc!r}")
        self.pdc = pdc

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.pdc == "cd":  # the paper's form: conv minus conv with the kernel sum as 1x1
            y = F.conv2d(x, self.weight, padding=1, groups=self.groups)
            return y - F.conv2d(x, self.weight.sum((2, 3), keepdim=True), groups=self.groups)
        k = plain_kernel(self.pdc, self.weight)
        return F.conv2d(x, k, padding=k.shape[-1] // 2, groups=self.groups)

    def to_plain(self) -> nn.Conv2d:
        """Equivalent plain conv: 3x3 for cd/ad/cv, 5x5 with padding 2 for rd."""
        k = plain_kernel(self.pdc, self.weight.detach())
        size = k.shape[-1]
        conv = nn.Conv2d(self.in_channels, self.out_channels, size, padding=size // 2,
                         groups=self.groups, bias=False)
        with torch.no_grad():
            conv.weight.copy_(k)
        return conv


class Block(nn.Module):
    """Depthwise PDC -> ReLU -> 1x1 conv, plus residual. A downsampling block max-pools
    2x2 first and maps the residual through a 1x1 shortcut conv with bias."""

    def __init__(self, pdc: str, cin: int, cout: int, downsample: bool):
        super().__init__()
        self.downsample = downsample
        if downsample:
            self.pool = nn.MaxPool2d(2, 2)
            self.shortcut = nn.Conv2d(cin, cout, 1)
        self.conv1 = PDConv(pdc, cin, cin, groups=cin)
        self.conv2 = nn.Conv2d(cin, cout, 1, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.downsample:
            x = self.pool(x)
        # In-place ops save memory traffic; none of the overwritten tensors is needed for
        # the backward pass.
        y = self.conv2(F.relu(self.conv1(x), inplace=True))
        return y.add_(self.shortcut(x) if self.downsample else x)


class CDCM(nn.Module):
    """Compact dilation convolution module: ReLU, 1x1 conv, sum of four dilated 3x3 convs."""

    def __init__(self, cin: int, width: int):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, width, 1)
        for i, d in enumerate(CDCM_DILATIONS, 1):
            setattr(self, f"conv2_{i}",
                    nn.Conv2d(width, width, 3, padding=d, dilation=d, bias=False))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.conv1(F.relu(x))
        return sum(getattr(self, f"conv2_{i}")(x) for i in range(1, len(CDCM_DILATIONS) + 1))


class CSAM(nn.Module):
    """Compact spatial attention: ReLU, 1x1 conv to 4, 3x3 conv to 1, sigmoid, multiply."""

    def __init__(self, channels: int):
        super().__init__()
        self.conv1 = nn.Conv2d(channels, 4, 1)
        self.conv2 = nn.Conv2d(4, 1, 3, padding=1, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * torch.sigmoid(self.conv2(self.conv1(F.relu(x))))


class SideHead(nn.Module):
    """1x1 conv reducing a stage's features to one edge-logit channel."""

    def __init__(self, channels: int):
        super().__init__()
        self.conv = nn.Conv2d(channels, 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(x)


class PiDiNet(nn.Module):
    """PiDiNet with base width `channels` (C); stages have C, 2C, 4C, 4C channels.

    forward(x) takes normalised RGB (N,3,H,W) and returns [side1..side4, fused], each an
    (N,1,H,W) edge-probability map.
    """

    def __init__(self, channels: int, cdcm_width: int | None = None, csam: bool = False,
                 pdcs: tuple[str, ...] = CARV4):
        super().__init__()
        stage_channels = (channels, 2 * channels, 4 * channels, 4 * channels)
        self.init_block = PDConv(pdcs[0], 3, channels)
        self.stage_names: list[list[str]] = []
        cin, layer = channels, 1
        for s, (n_blocks, cout) in enumerate(zip(STAGE_BLOCKS, stage_channels), 1):
            names = []
            for b in range(1, n_blocks + 1):
                names.append(f"block{s}_{b}")
                setattr(self, names[-1], Block(pdcs[layer], cin, cout, s > 1 and b == 1))
                cin, layer = cout, layer + 1
            self.stage_names.append(names)

        head_channels = stage_channels
        self.dilations = None
        if cdcm_width:
            self.dilations = nn.ModuleList(CDCM(c, cdcm_width) for c in stage_channels)
            head_channels = (cdcm_width,) * 4
        self.attentions = nn.ModuleList(CSAM(c) for c in head_channels) if csam else None
        self.conv_reduces = nn.ModuleList(SideHead(c) for c in head_channels)
        self.classifier = nn.Conv2d(4, 1, 1)
        # The fused map starts as the mean of the side maps.
        nn.init.constant_(self.classifier.weight, 0.25)
        nn.init.zeros_(self.classifier.bias)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        size = x.shape[-2:]
        x = self.init_block(x)
        sides = []
        for i, names in enumerate(self.stage_names):
            for name in names:
                x = getattr(self, name)(x)
            f = x
            if self.dilations is not None:
                f = self.dilations[i](f)
            if self.attentions is not None:
                f = self.attentions[i](f)
            # 1x1 conv before upsampling: both are linear, so the order does not matter.
            e = self.conv_reduces[i](f)
            sides.append(F.interpolate(e, size, mode="bilinear", align_corners=False))
        fused = self.classifier(torch.cat(sides, 1))
        return [torch.sigmoid(e) for e in sides + [fused]]

    def convert(self) -> PiDiNet:
        """Copy in which every PDC is replaced by its equivalent plain conv (for inference)."""
        plain = copy.deepcopy(self)
        for name, module in list(plain.named_modules()):
            if isinstance(module, PDConv):
                parent, _, attr = name.rpartition(".")
                setattr(plain.get_submodule(parent), attr, module.to_plain())
        return plain


# ---------------------------------------------------------------- fast inference path
# The converted model's fused output, computed with fewer passes over memory (stage 1 runs at full
# resolution with 20 channels and is memory-bound): oneDNN convolutions with the ReLU, sigmoid or
# residual add as a post-op, the CDCM's four dilated convs accumulated into one tensor, and only the
# fused map's sigmoid. Same arithmetic as forward() up to float rounding (about 1e-7); 0.88x the
# time of forward() per 256 x 256 image on one thread (the other savings are in EdgeDetector).

def _onednn_available() -> bool:
    try:
        return torch.backends.mkldnn.is_available() and bool(torch.ops.mkldnn._convolution_pointwise)
    except (AttributeError, RuntimeError):
        return False


ONEDNN = _onednn_available()


def _conv(conv: nn.Conv2d, x: torch.Tensor, post: str = "none") -> torch.Tensor:
    """conv(x), then "relu", "sigmoid" or nothing ("none"), as one oneDNN call where available."""
    if ONEDNN:
        return torch.ops.mkldnn._convolution_pointwise(
            x, conv.weight, conv.bias, conv.padding, conv.stride, conv.dilation, conv.groups, post, [], "")
    y = conv(x)
    if post == "relu":
        return F.relu(y, inplace=True)
    return torch.sigmoid_(y) if post == "sigmoid" else y


def _conv_add_(acc: torch.Tensor, conv: nn.Conv2d, x: torch.Tensor) -> torch.Tensor:
    """acc += conv(x), in place: oneDNN writes the sum straight into acc."""
    if ONEDNN:
        return torch.ops.mkldnn._convolution_pointwise_.binary(
            acc, x, conv.weight, conv.bias, conv.padding, conv.stride, conv.dilation, conv.groups,
            "add", None, None, [], "")
    return acc.add_(conv(x))


def _block_fast(b: Block, x: torch.Tensor) -> torch.Tensor:
    """Block.forward; overwrites x (the caller's activations) unless it downsamples."""
    if b.downsample:
        x = b.pool(x)
        residual = _conv(b.shortcut, x)
    else:
        residual = x
    return _conv_add_(residual, b.conv2, _conv(b.conv1, x, "relu"))


def _cdcm_fast(c: CDCM, x: torch.Tensor) -> torch.Tensor:
    y = _conv(c.conv1, F.relu(x))
    acc = _conv(c.conv2_1, y)
    for i in range(2, len(CDCM_DILATIONS) + 1):
        _conv_add_(acc, getattr(c, f"conv2_{i}"), y)
    return acc


def _side_fast(net: PiDiNet, i: int, f: torch.Tensor) -> torch.Tensor:
    """Side logits of stage features f: CDCM, then the 1x1 head of the attention-weighted map.
    The attention is one value per pixel, so head(f * a) = a * (w . f) + b: the 8-channel
    product f * a is never formed."""
    if net.dilations is not None:
        f = _cdcm_fast(net.dilations[i], f)
    head = net.conv_reduces[i].conv
    if net.attentions is None:
        return _conv(head, f)
    a = net.attentions[i]
    att = _conv(a.conv2, _conv(a.conv1, F.relu(f)), "sigmoid")
    return torch.addcmul(head.bias.view(1, -1, 1, 1), F.conv2d(f, head.weight), att)


def fused_edges(net: PiDiNet, x: torch.Tensor) -> torch.Tensor:
    """forward(x)[-1] of a converted model (no PDConv): the fused edge probability (N,1,H,W);
    fastest with model and x in channels_last. Overwrites its intermediate activations in place,
    so call it under torch.inference_mode() or torch.no_grad()."""
    if isinstance(net.init_block, PDConv):
        raise ValueError("fused_edges needs a converted model: call convert() first")
    size = x.shape[-2:]
    x = _conv(net.init_block, x)
    sides = []
    for i, names in enumerate(net.stage_names):
        for name in names:
            x = _block_fast(getattr(net, name), x)
        e = _side_fast(net, i, x)
        # stage 1 is already at full size; interpolating it would be a copy
        sides.append(e if e.shape[-2:] == size else
                     F.interpolate(e, size, mode="bilinear", align_corners=False))
    return _conv(net.classifier, torch.cat(sides, 1), "sigmoid")


def build_pidinet(variant: str) -> PiDiNet:
    """The paper's models: "tiny", "small", "full" (CSAM + CDCM) and their "-l" versions
    without CSAM and CDCM."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown PiDiNet variant {variant!r}; expected one of {list(VARIANTS)}")
    channels, cdcm_width, csam = VARIANTS[variant]
    return PiDiNet(channels, cdcm_width, csam)


StateSource = str | PathLike | Mapping


def read_state_dict(source: StateSource) -> dict[str, torch.Tensor]:
    """State dict from a file or mapping; accepts {'state_dict': ...} wrappers and strips
    the "module." prefix that DataParallel adds."""
    if not isinstance(source, Mapping):
        source = torch.load(source, map_location="cpu", weights_only=True)
    state = source.get("state_dict", source)
    return {k.removeprefix("module."): v for k, v in state.items()}


def load_official(path: str | PathLike, variant: str) -> PiDiNet:
    """PiDiNet with an official checkpoint (e.g. table5_pidinet-tiny.pth) loaded strictly."""
    model = build_pidinet(variant)
    model.load_state_dict(read_state_dict(path), strict=True)
    return model


def load_pidinet(variant: str, weights: StateSource | None = None) -> PiDiNet:
    """The unconverted model in eval mode: `weights` (an official checkpoint, our weights file or
    a state_dict) or, with None, the shipped weights of `variant`; loaded strictly."""
    model = build_pidinet(variant)
    model.load_state_dict(_shipped_state_dict(variant) if weights is None else read_state_dict(weights),
                          strict=True)
    return model.eval()


@torch.inference_mode()
def official_edge_map(model: PiDiNet, rgb: np.ndarray) -> np.ndarray:
    """The edge map the official implementation saves for one uint8 RGB image (H,W,3): the
    image scaled to [0, 1] and normalised with the ImageNet mean and std, the fused (last)
    output (already a sigmoid), times 255 and truncated to uint8 (H,W)."""
    x = torch.from_numpy(np.array(rgb, dtype=np.uint8)).permute(2, 0, 1).float().div(255.0)
    mean = torch.tensor(IMAGENET_MEAN).view(3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(3, 1, 1)
    prob = model(((x - mean) / std)[None])[-1][0, 0].numpy()
    return (prob * 255).astype(np.uint8)


def pidinet_loss(outputs: list[torch.Tensor], target: torch.Tensor, lam: float = 1.1,
                 ignore: torch.Tensor | None = None) -> torch.Tensor:
    """Class-weighted BCE summed over all outputs and pixels.

    target is (N,1,H,W) or (N,H,W): 1 edge, 0 non-edge, strictly in between uncertain.
    ignore (optional, bool, same shape) marks further uncertain pixels. Per image, with
    N+ / N- the certain positives / negatives and N = N+ + N-, positives weigh N-/N,
    negatives lam*N+/N, uncertain pixels 0.
    """
    shape = outputs[0].shape
    target = target.reshape(shape).to(outputs[0].dtype)
    pos, neg = target == 1, target == 0
    if ignore is not None:
        certain = ~ignore.reshape(shape).bool()
        pos, neg = pos & certain, neg & certain
    n_pos = pos.sum((1, 2, 3), keepdim=True).to(target.dtype)
    n_neg = neg.sum((1, 2, 3), keepdim=True).to(target.dtype)
    n = (n_pos + n_neg).clamp(min=1)
    weight = pos * (n_neg / n) + neg * (lam * n_pos / n)
    return sum(F.binary_cross_entropy(p, target, weight=weight, reduction="sum")
               for p in outputs)


class MissingWeightsError(FileNotFoundError):
    """No trained weights are shipped for the requested PiDiNet variant."""


def shipped_weights_name(variant: str) -> str:
    return f"pidinet_{variant.replace('-', '_')}_sim.pt"


def _shipped_state_dict(variant: str) -> dict[str, torch.Tensor]:
    resource = files("testbed") / "data" / shipped_weights_name(variant)
    if not resource.is_file():
        raise MissingWeightsError(
            f"no shipped PiDiNet weights for variant {variant!r}: expected package data "
            f"testbed/data/{shipped_weights_name(variant)}. Train them first, or pass "
            f"weights=<path or state_dict> to EdgeDetector.")
    with as_file(resource) as path:
        return read_state_dict(path)


def _use_torch_threads(n: int) -> None:
    """Set torch's (process-wide) intra-op thread count, and leave it: changing it rebuilds the
    thread pool, which cost 35 ms a call on 2 cores, 4x the inference of one 128 x 96 image."""
    if torch.get_num_threads() != n:
        torch.set_num_threads(n)


def _keep_activation_pages() -> None:
    """Free one 31 MiB block, so that glibc serves blocks up to that size from its heap and keeps
    up to 62 MiB of it free: glibc sets its mmap threshold to the largest block freed so far (at
    most 32 MiB) and its trim threshold to twice that. Before, each pass got the 5 MiB activations
    of a 256 x 256 image as fresh pages and page-faulted them in (0 vs 2,500-4,000 faults per
    image, 20% of the time); glibc reaches the same state by itself once anything frees a block
    that large."""
    del_me = torch.empty(31 << 20, dtype=torch.uint8)
    del del_me


PRECISIONS = ("float32", "bfloat16", "auto")
BACKENDS = ("auto", "torch", "openvino", "cuda")
_said_auto = False


def native_bfloat16() -> bool:
    """Whether oneDNN runs bfloat16 convolutions natively on this CPU (AVX512-BF16, AMX)."""
    try:
        return ONEDNN and bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


@functools.cache
def bfloat16_available() -> bool:
    """Whether this CPU computes the edge network's bfloat16 convolutions at all: oneDNN's bfloat16
    path needs AVX512 (BW, VL, DQ) or AVX-NE-CONVERT and raises elsewhere. Probed with one tiny
    convolution through the same call the network makes."""
    conv = nn.Conv2d(3, 4, 3, padding=1).to(torch.bfloat16)
    x = torch.zeros(1, 3, 8, 8, dtype=torch.bfloat16).to(memory_format=torch.channels_last)
    try:
        with torch.inference_mode():
            _conv(conv, x, "relu")
    except RuntimeError:
        return False
    return True


def resolve_precision(precision: str) -> str:
    """The arithmetic the edge network will run in. `auto` is bfloat16 where the CPU computes it
    natively, else float32 (said once on stderr); an explicit bfloat16 the CPU cannot compute is a
    ConfigError (one line, before any run starts)."""
    global _said_auto
    if precision not in PRECISIONS:
        raise ValueError(f"edge precision must be one of {', '.join(PRECISIONS)}, not {precision!r}")
    if precision == "auto":
        if native_bfloat16() and bfloat16_available():
            return "bfloat16"
        if not _said_auto:
            sys.stderr.write("testbed: perception.edge_precision=auto runs float32: this CPU has no native "
                             "bfloat16\n")
            _said_auto = True
        return "float32"
    if precision == "bfloat16":
        require_bfloat16()
    return precision


def require_bfloat16() -> None:
    """Raise ConfigError unless this CPU computes bfloat16 convolutions."""
    from testbed.config import ConfigError

    if not bfloat16_available():
        raise ConfigError("perception.edge_precision=bfloat16: this CPU cannot run bfloat16 convolutions "
                          "(oneDNN needs AVX512 BW/VL/DQ or AVX-NE-CONVERT); use float32 or auto")


def resolve_backend(backend: str, precision: str) -> str:
    """What runs the network: "openvino" for float32 where the openvino package imports and
    `backend` is auto or openvino, "cuda" when asked for, else "torch". An explicit openvino or
    cuda that cannot run (not installed, bfloat16, no device) is a ConfigError (one line)."""
    from testbed.config import ConfigError
    from testbed.perception.pidinet_openvino import openvino_available

    if backend not in BACKENDS:
        raise ValueError(f"edge backend must be one of {', '.join(BACKENDS)}, not {backend!r}")
    if backend == "torch":
        return "torch"
    if backend == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError("perception.edge_backend=cuda: torch sees no CUDA device; use edge_backend=auto")
        return "cuda"
    if backend == "openvino":
        if precision != "float32":
            raise ConfigError(f"perception.edge_backend=openvino runs float32 only, not {precision}; "
                              "use edge_backend=torch or auto")
        if not openvino_available():
            raise ConfigError("perception.edge_backend=openvino: the openvino package is not installed "
                              "(pip install 'testbed[openvino]'); use edge_backend=torch or auto")
        return "openvino"
    return "openvino" if precision == "float32" and openvino_available() else "torch"


# Images per forward pass are chosen so a pass holds about this many pixels (one 256 x 256 image):
# a batch of six 256 x 256 images has 31 MB per 20-channel activation, which misses the caches;
# one image at a time took 0.8x the time of six at once.
CHUNK_PIXELS = 256 * 256


class EdgeDetector:
    """Batched edge detection with a converted (plain-conv) PiDiNet: through OpenVINO
    (perception/pidinet_openvino.py), torch's `fused_edges` on the CPU or torch on a CUDA GPU,
    as `backend` says.

    weights: None (the shipped testbed/data weights for `variant`), a path, or a state_dict.
    threads: with 1, torch's process-wide thread count is set to 1 (and kept). With more, a
    batch is split across `threads` worker threads, one torch thread each (images are
    independent, so no thread waits on another; torch's own intra-op threads spin at every
    layer and slowed to 3x on cores shared with other processes); a single image uses
    `threads` intra-op threads.
    precision: "float32", "bfloat16" (weights and activations; the probabilities differ from
    float32's by about 0.01), or "auto": bfloat16 where the CPU computes it
    natively (oneDNN on AVX512-BF16 or AMX), else float32. `self.precision` says which it is.
    backend: "auto" (OpenVINO for float32 where installed, else torch), "torch", "openvino" or
    "cuda" (a whole batch in one pass on the GPU); `self.backend` says which runs and
    `self.device` where. OpenVINO compiles the network for each new image size on
    first use (seconds) and runs a batch with `threads` threads of its own.
    """

    def __init__(self, variant: str = "tiny", weights: StateSource | None = None,
                 threads: int = 1, precision: str = "float32", backend: str = "auto"):
        model = build_pidinet(variant)
        state = _shipped_state_dict(variant) if weights is None else read_state_dict(weights)
        model.load_state_dict(state, strict=True)
        self.precision = resolve_precision(precision)
        self.dtype = torch.bfloat16 if self.precision == "bfloat16" else torch.float32
        self.threads = threads
        self.backend = resolve_backend(backend, self.precision)
        self.device = torch.device("cuda" if self.backend == "cuda" else "cpu")
        self.model = model.convert().eval().to(self.dtype).to(memory_format=torch.channels_last)
        if self.backend == "cuda":
            self.model = self.model.to(self.device)
        self._openvino = None
        if self.backend == "openvino":
            from testbed.perception.pidinet_openvino import OpenVinoEdges

            self._openvino = OpenVinoEdges(self.model, threads)
        self._pool: ThreadPoolExecutor | None = None
        _keep_activation_pages()
        std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
        # ImageNet normalisation of uint8 input as one multiply-add: x * scale - offset.
        self._scale = 1.0 / (255.0 * std)
        self._offset = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1) / std

    def predict(self, rgb_batch: np.ndarray) -> np.ndarray:
        """uint8 RGB images (N,H,W,3) -> fused edge probabilities, float32 (N,H,W)."""
        rgb = np.asarray(rgb_batch)
        if rgb.dtype != np.uint8 or rgb.ndim != 4 or rgb.shape[-1] != 3:
            raise ValueError(f"expected uint8 (N,H,W,3), got {rgb.dtype} {rgb.shape}")
        out = np.empty(rgb.shape[:3], np.float32)
        if self._openvino is not None:
            # the same normalisation as _run, in float32; OpenVINO threads the batch itself
            x = rgb.transpose(0, 3, 1, 2).astype(np.float32) * self._scale.numpy() - self._offset.numpy()
            out[:] = self._openvino.fused(x)[:, 0]
            return out
        if self.backend == "cuda":
            out[:] = self._run_cuda(rgb)
            return out
        _use_torch_threads(self.threads)
        workers = min(self.threads, len(rgb))
        if workers <= 1:
            self._run(rgb, out)
            return out
        if self._pool is None:
            self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="edges",
                                            initializer=torch.set_num_threads, initargs=(1,))
        parts = np.array_split(np.arange(len(rgb)), workers)
        for f in [self._pool.submit(self._run, rgb[p[0]:p[-1] + 1], out[p[0]:p[-1] + 1])
                  for p in parts]:
            f.result()
        return out

    def _run_cuda(self, rgb: np.ndarray) -> np.ndarray:
        """The whole batch on the GPU in one pass, through the module's own forward (the fused
        oneDNN calls are CPU only); TF32 off, so that float32 means float32 as on the CPU."""
        scale, offset = self._scale.to(self.device), self._offset.to(self.device)
        with torch.inference_mode(), torch.backends.cudnn.flags(enabled=True, allow_tf32=False):
            x = torch.from_numpy(rgb).to(self.device).permute(0, 3, 1, 2).float()
            x = (x * scale - offset).to(self.dtype).contiguous(memory_format=torch.channels_last)
            return self.model(x)[-1][:, 0].float().cpu().numpy()

    def _run(self, rgb: np.ndarray, out: np.ndarray) -> None:
        """Edge probabilities of `rgb` into `out`, CHUNK_PIXELS at a time, on this thread."""
        pixels = CHUNK_PIXELS * 4 // self.dtype.itemsize   # bfloat16 activations take half the room
        step = max(1, pixels // (rgb.shape[1] * rgb.shape[2]))
        with torch.inference_mode():  # thread-local: entered on each worker
            for i in range(0, len(rgb), step):
                # NHWC memory viewed as NCHW is already channels_last.
                x = torch.from_numpy(rgb[i:i + step]).permute(0, 3, 1, 2).float()
                x = (x * self._scale - self._offset).to(self.dtype)
                out[i:i + step] = fused_edges(self.model, x)[:, 0].float().numpy()
