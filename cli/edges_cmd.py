"""`testbed edges`: train the PiDiNet Tiny edge model on simulated images, score it,
write edge maps of image files as the official implementation does, and compare such maps.
Heavy modules (torch, pybullet) are imported inside the commands."""
from __future__ import annotations

import os
from pathlib import Path

import click

from testbed.cli.options import BadInput, FiniteFloatRange

TRAIN_SEED = 0
EVAL_SEED = 1_000_003   # keep equal to testbed.edge_training.train.EVAL_SEED


def user_weights_path() -> Path:
    """Where `edges train` saves by default: the user's data folder, never the shipped file
    ($XDG_DATA_HOME/testbed, else ~/.local/share/testbed)."""
    root = os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share"
    return Path(root) / "testbed" / "pidinet_tiny_sim.pt"


@click.group()
def edges():
    """PiDiNet edge model: train on simulated views, evaluate against Canny, predict, compare."""


@edges.command()
@click.option("--images", default=2000, show_default=True, type=click.IntRange(2),
              help="training images to generate (cached)")
@click.option("--seed", default=TRAIN_SEED, show_default=True, type=int, help="training-data seed")
@click.option("--minutes", default=14.0, show_default=True, type=FiniteFloatRange(0, min_open=True),
              help="wall-clock budget of the optimisation loop")
@click.option("--out", type=click.Path(dir_okay=False), default=None,
              show_default="$XDG_DATA_HOME/testbed/pidinet_tiny_sim.pt, else ~/.local/share/testbed/...",
              help="weights file; the episodes use the shipped testbed/data/pidinet_tiny_sim.pt, "
                   "replaced only when named here")
@click.option("--eval-images", default=200, show_default=True, type=click.IntRange(1),
              help="held-out images scored after training")
def train(images, seed, minutes, out, eval_images):
    """Train PiDiNet Tiny; save weights and a JSON record beside them."""
    from testbed.edge_training import train as edge_train

    if seed == EVAL_SEED:
        raise click.UsageError(f"seed {EVAL_SEED} is the held-out evaluation seed")
    out = Path(out) if out else user_weights_path()
    out.parent.mkdir(parents=True, exist_ok=True)
    command = (f"testbed edges train --images {images} --seed {seed} --minutes {minutes:g}"
               f" --eval-images {eval_images} --out {out}")
    edge_train.train(n_images=images, seed=seed, minutes=minutes, out=out, eval_images=eval_images,
                     command=command, log=click.echo)


@edges.command("eval")
@click.option("--images", default=200, show_default=True, type=click.IntRange(1),
              help="held-out images to score")
@click.option("--seed", default=EVAL_SEED, show_default=True, type=int, help="held-out data seed")
@click.option("--weights", type=click.Path(exists=True, dir_okay=False), default=None,
              help="our weights [default: the shipped file]")
@click.option("--official", type=click.Path(exists=True, dir_okay=False), default=None,
              help="official table5_pidinet-tiny.pth [default: ../shared/pidinet/ if present]")
@click.option("--precision", type=click.Choice(["float32", "bfloat16", "auto"]), default="float32",
              show_default=True, help="PiDiNet arithmetic (perception.edge_precision)")
def eval_cmd(images, seed, weights, official, precision):
    """ODS / OIS of our weights, of Canny at its best thresholds and of the official model."""
    from testbed.edge_training import train as edge_train
    from testbed.perception.pidinet import MissingWeightsError

    try:
        edge_train.evaluate(weights, images, seed, official=official, precision=precision, log=click.echo)
    except MissingWeightsError as e:
        raise click.ClickException(str(e)) from None


VARIANTS = ("tiny", "tiny-l", "small", "small-l", "full", "full-l")   # = pidinet.VARIANTS


def variant_of_checkpoint(path: str) -> str | None:
    """The variant an official checkpoint's file name gives: table5_pidinet-tiny-l.pth is
    tiny-l, table5_pidinet.pth the full model; None for other names."""
    stem = Path(path).name.removesuffix(".pth")
    if not stem.startswith("table5_pidinet"):
        return None
    v = stem.removeprefix("table5_pidinet").lstrip("-") or "full"
    v = "full-l" if v == "l" else v
    return v if v in VARIANTS else None


def check_image(path: str) -> None:
    """An image file PIL can decode (header and data), else BadInput naming it."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            im.load()
    except (OSError, SyntaxError, ValueError, Image.DecompressionBombError) as e:
        raise BadInput(f"{path} is not a readable image: {' '.join(str(e).split())[:120]}") from None


def read_checkpoint(path: str) -> dict:
    """The state dict in a weights file, else BadInput naming it (not a torch file,
    truncated, or holding something other than a mapping of tensors)."""
    import pickle
    import zipfile

    from testbed.perception.pidinet import read_state_dict

    try:
        return read_state_dict(path)
    except (pickle.UnpicklingError, EOFError, RuntimeError, ValueError, OSError, zipfile.BadZipFile,
            AttributeError, TypeError, KeyError) as e:
        # torch's unpickling errors run over many lines of advice: name the kind only
        reason = type(e).__name__ if isinstance(e, pickle.UnpicklingError) else " ".join(str(e).split())[:120]
        raise BadInput(f"{path} is not a PyTorch weights file ({reason or type(e).__name__})") from None


@edges.command()
@click.argument("images", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False))
@click.option("--checkpoint", type=click.Path(exists=True, dir_okay=False), default=None,
              help="official checkpoint (e.g. ../shared/pidinet/table5_pidinet-tiny.pth) or our "
                   "weights [default: the shipped weights]")
@click.option("--variant", type=click.Choice(VARIANTS), default=None,
              help="model width [default: from an official checkpoint's file name, else tiny]")
@click.option("--out", type=click.Path(file_okay=False), required=True, help="folder for the edge maps")
def predict(images, checkpoint, variant, out):
    """Edge maps of IMAGE files as the official implementation writes them: one 8-bit PNG per
    image, same name with .png, 255 x edge probability of the fused output."""
    import numpy as np
    from PIL import Image

    from testbed import preflight
    from testbed.perception.pidinet import MissingWeightsError, load_pidinet, official_edge_map

    names = [Path(p).stem + ".png" for p in images]
    if len(set(names)) < len(names):
        raise click.UsageError("two images share a file name: their edge maps would overwrite each other")
    for path in images:
        check_image(path)
    preflight.check_out_dir(out)
    variant = variant or (variant_of_checkpoint(checkpoint) if checkpoint else None) or "tiny"
    try:
        model = load_pidinet(variant, read_checkpoint(checkpoint) if checkpoint else None)
    except MissingWeightsError as e:
        raise click.ClickException(str(e)) from None
    except RuntimeError as e:   # load_state_dict(strict=True): keys or shapes of another variant
        detail = str(e).splitlines()[1].strip()[:120] if "\n" in str(e) else str(e)[:120]
        raise BadInput(f"{checkpoint} does not load into PiDiNet {variant} (wrong --variant?): "
                       f"{detail}") from None
    Path(out).mkdir(parents=True, exist_ok=True)
    for path, name in zip(images, names):
        with Image.open(path) as im:   # as the official loader: PIL, converted to RGB
            rgb = np.asarray(im.convert("RGB"))
        Image.fromarray(official_edge_map(model, rgb)).save(Path(out) / name)
        click.echo(Path(out) / name)


@edges.command()
@click.argument("ours", type=click.Path(file_okay=False))
@click.argument("reference", type=click.Path(file_okay=False))
@click.option("--tolerance", default=1, show_default=True, type=click.IntRange(0, 255),
              help="largest grey-level difference a pixel may have (1 allows float rounding at "
                   "the uint8 truncation)")
def compare(ours, reference, tolerance):
    """Compare edge maps of OURS (from `testbed edges predict`) with REFERENCE maps of the same
    images from the official implementation, matched by file name; exit 1 if any differs."""
    from testbed.edge_training.compare import EdgeCompareError, compare_edge_maps

    try:
        rows = compare_edge_maps(ours, reference)
    except EdgeCompareError as e:
        raise click.ClickException(str(e)) from None
    click.echo(f"{'image':28s} {'max diff':>8s} {'mean diff':>9s} {'pixels differing':>16s}")
    for r in rows:
        flag = "" if r.agrees(tolerance) else "  DIFFERS"
        click.echo(f"{r.name[:28]:28s} {r.max_diff:8d} {r.mean_diff:9.4f} {100 * r.differing:15.3f}%{flag}")
    bad = sum(not r.agrees(tolerance) for r in rows)
    click.echo(f"{len(rows) - bad} of {len(rows)} edge maps agree within {tolerance} grey level(s)")
    if bad:
        raise SystemExit(1)


if __name__ == "__main__":   # python -m testbed.cli.edges_cmd, before the group is registered
    edges()
