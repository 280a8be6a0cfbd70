"""Train PiDiNet Tiny on simulated images (edge_training.data) and evaluate it against Canny.

Training: the unconverted model (pixel-difference convs), pidinet_loss (class-weighted BCE
over the four side maps and the fused map, lambda 1.1), Adam lr 0.005, weight decay 1e-4,
random horizontal flips and random crops, channels_last (about twice as fast on CPU as
NCHW for the depthwise convs), torch.set_num_threads(2), for a fixed wall-clock budget with
the learning rate on a cosine over that budget. The pixels right beside a ground-truth edge
are left out of the loss: the ground truth marks the nearer side of an outline, and which
side is which is not the model's business (the evaluation tolerance takes either).

The saved file is the state_dict of the unconverted model, which `EdgeDetector` loads and
converts; a JSON record beside it says how it was made and how it scores.
"""
from __future__ import annotations

import datetime as dt
import json
import math
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch

import testbed

VARIANT = "tiny"
TRAIN_SEED = 0
EVAL_SEED = 1_000_003          # held-out worlds and views, never used for training
DEFAULT_OUT = Path(testbed.__file__).resolve().parent / "data" / "pidinet_tiny_sim.pt"
OFFICIAL_NAME = "table5_pidinet-tiny.pth"


def official_default() -> Path:
    """Where the official Tiny checkpoint lives if present (never copied into the repo)."""
    return Path(testbed.__file__).resolve().parents[2] / "shared" / "pidinet" / OFFICIAL_NAME


def _ignore_ring(gt: torch.Tensor) -> torch.Tensor:
    """Pixels within one pixel (8-neighbourhood) of an edge, but not on it."""
    near = torch.nn.functional.max_pool2d(gt, 3, stride=1, padding=1)
    return (near > 0) & (gt == 0)


def _normalise(rgb_u8: torch.Tensor) -> torch.Tensor:
    """uint8 N,H,W,3 -> ImageNet-normalised float N,3,H,W in channels_last memory."""
    from testbed.perception.pidinet import IMAGENET_MEAN, IMAGENET_STD

    x = rgb_u8.permute(0, 3, 1, 2).float() / 255.0
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    return ((x - mean) / std).contiguous(memory_format=torch.channels_last)


def augment(rgb: np.ndarray, gt: np.ndarray, crop: tuple[int, int], rng: np.random.Generator):
    """Random crop (h, w) at the same place in each image and its ground truth, then a
    random horizontal flip per image."""
    n, h, w = gt.shape
    ch, cw = min(crop[0], h), min(crop[1], w)
    out_rgb = np.empty((n, ch, cw, 3), np.uint8)
    out_gt = np.empty((n, ch, cw), np.float32)
    for i in range(n):
        y0, x0 = rng.integers(0, h - ch + 1), rng.integers(0, w - cw + 1)
        r, g = rgb[i, y0:y0 + ch, x0:x0 + cw], gt[i, y0:y0 + ch, x0:x0 + cw]
        if rng.random() < 0.5:
            r, g = r[:, ::-1], g[:, ::-1]
        out_rgb[i], out_gt[i] = r, g
    return out_rgb, out_gt


def train_step(model, opt, rgb: np.ndarray, gt: np.ndarray) -> float:
    """One Adam step on a batch (uint8 N,H,W,3 and 0/1 N,H,W); returns the loss per image."""
    from testbed.perception.pidinet import pidinet_loss

    x = _normalise(torch.from_numpy(np.ascontiguousarray(rgb)))
    y = torch.from_numpy(np.ascontiguousarray(gt, dtype=np.float32))[:, None]
    loss = pidinet_loss(model(x), y, lam=1.1, ignore=_ignore_ring(y))
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return float(loss.detach()) / len(rgb)


def new_model(seed: int = 0):
    from testbed.perception.pidinet import build_pidinet

    torch.manual_seed(seed)
    return build_pidinet(VARIANT).to(memory_format=torch.channels_last)


def new_optimizer(model, lr: float = 0.005, weight_decay: float = 1e-4):
    return torch.optim.Adam(model.parameters(), lr=lr, weight_decay=weight_decay)


def train(n_images: int = 2000, seed: int = TRAIN_SEED, minutes: float = 14.0,
          out: str | Path = DEFAULT_OUT, batch: int = 16, crop: tuple[int, int] = (80, 112),
          lr: float = 0.005, weight_decay: float = 1e-4, threads: int = 2,
          eval_images: int = 200, eval_seed: int = EVAL_SEED, official: str | Path | None = None,
          command: str | None = None, log=print) -> dict:
    """Generate (or load the cached) training set, train for `minutes` of wall clock, save
    the state_dict to `out` and a JSON record beside it (with the held-out scores)."""
    from testbed.edge_training import data as edge_data

    t_start = time.perf_counter()
    torch.set_num_threads(threads)
    rgb, gt = edge_data.load_or_generate(n_images, seed, log=log)
    t_data = time.perf_counter() - t_start
    log(f"data: {n_images} images {rgb.shape[2]}x{rgb.shape[1]} in {t_data:.0f} s")

    model = new_model(seed)
    opt = new_optimizer(model, lr, weight_decay)
    rng = np.random.default_rng(seed)
    budget = minutes * 60.0
    t0 = time.perf_counter()
    steps = seen = 0
    recent: list[float] = []
    model.train()
    while True:
        elapsed = time.perf_counter() - t0
        if elapsed >= budget:
            break
        for group in opt.param_groups:   # cosine over the wall-clock budget
            group["lr"] = lr * 0.5 * (1 + math.cos(math.pi * elapsed / budget))
        idx = rng.choice(n_images, size=min(batch, n_images), replace=False)
        loss = train_step(model, opt, *augment(rgb[idx], gt[idx], crop, rng))
        recent = (recent + [loss])[-100:]
        steps += 1
        seen += len(idx)
        if steps % 50 == 0:
            log(f"step {steps:5d}  epoch {seen / n_images:5.2f}  loss/img {np.mean(recent):8.1f}  "
                f"lr {opt.param_groups[0]['lr']:.5f}  {elapsed / 60:5.1f} min")
    train_s = time.perf_counter() - t0
    final_loss = float(np.mean(recent)) if recent else float("nan")

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save({k: v.detach().contiguous().clone() for k, v in model.state_dict().items()}, out)
    log(f"saved {out} ({out.stat().st_size / 1024:.0f} KiB) after {steps} steps, "
        f"{seen / n_images:.2f} epochs, {train_s / 60:.1f} min")

    scores = evaluate(out, eval_images, eval_seed, official=official, threads=threads, log=log)
    record = {
        "variant": VARIANT,
        "data_seed": seed, "n_images": n_images, "resolution": [int(rgb.shape[2]), int(rgb.shape[1])],
        "eval_seed": eval_seed, "eval_images": eval_images,
        "command": command or " ".join(shlex.quote(a) for a in sys.argv),
        "argv": sys.argv,
        "batch": batch, "crop_hw": list(crop), "lr": lr, "weight_decay": weight_decay,
        "lr_schedule": "cosine over the wall-clock budget", "loss": "pidinet_loss lam=1.1, "
        "1-px ring around edges ignored", "augmentation": "random crop + horizontal flip",
        "threads": threads, "minutes_budget": minutes, "steps": steps,
        "epochs": round(seen / n_images, 3), "data_s": round(t_data, 1), "train_s": round(train_s, 1),
        "wall_s": round(time.perf_counter() - t_start, 1), "final_train_loss_per_image": round(final_loss, 3),
        "scores": scores, "torch": torch.__version__,
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
    }
    out.with_suffix(".json").write_text(json.dumps(record, indent=2) + "\n")
    log(f"wrote {out.with_suffix('.json')}; whole command {record['wall_s'] / 60:.1f} min")
    return record


def _predict(detector, rgb: np.ndarray, batch: int = 32) -> list[np.ndarray]:
    return [m for i in range(0, len(rgb), batch) for m in detector.predict(rgb[i:i + batch])]


def evaluate(weights=None, n_images: int = 200, seed: int = EVAL_SEED, official=None,
             threads: int = 2, precision: str = "float32", log=print) -> dict:
    """ODS / OIS on `n_images` held-out simulated images for: our Tiny weights (`weights`,
    default the shipped file), Canny at its best thresholds, and the official Tiny checkpoint
    (`official`, default ../shared/pidinet/table5_pidinet-tiny.pth when it exists); both
    networks in `precision` (see EdgeDetector)."""
    from testbed.edge_training import data as edge_data
    from testbed.edge_training.evaluate import canny_best, ods_ois
    from testbed.perception.pidinet import EdgeDetector, resolve_precision

    rgb, gt = edge_data.load_or_generate(n_images, seed, log=log)
    gts = list(gt)
    def detector(w):
        return EdgeDetector(VARIANT, w, threads, precision=precision)

    scores = {"ours": ods_ois(_predict(detector(weights), rgb), gts),
              "canny": canny_best(rgb, gts)}
    scores["canny"]["thresholds"] = list(scores["canny"]["thresholds"])
    official = Path(official) if official is not None else official_default()
    if official.is_file():
        scores["official"] = ods_ois(_predict(detector(official), rgb), gts)
    elif official != official_default():
        raise FileNotFoundError(f"no official checkpoint at {official}")
    log(f"held-out: {n_images} images, seed {seed}, {rgb.shape[2]}x{rgb.shape[1]}, networks in "
        f"{resolve_precision(precision)}")
    names = {"ours": "PiDiNet Tiny (sim-trained)", "canny": "Canny (best thresholds)",
             "official": "PiDiNet Tiny (official BSDS)"}
    for key, s in scores.items():
        log(f"  {names[key]:<30} ODS {s['ods']:.3f}  OIS {s['ois']:.3f}")
    if "official" not in scores:
        log(f"  {names['official']:<30} (no checkpoint at {official})")
    log(f"  ours - canny ODS: {scores['ours']['ods'] - scores['canny']['ods']:+.3f}")
    return {k: {kk: (round(v, 4) if isinstance(v, float) else v) for kk, v in s.items()}
            for k, s in scores.items()}
