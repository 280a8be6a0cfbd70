"""`testbed edges`: train the PiDiNet Tiny edge model on simulated images and score it.
Heavy modules (torch, pybullet) are imported inside the commands."""
from __future__ import annotations

import click

TRAIN_SEED = 0
EVAL_SEED = 1_000_003   # keep equal to testbed.perception.edge_train.EVAL_SEED


@click.group()
def edges():
    """PiDiNet edge model: train on simulated views, evaluate against Canny."""


@edges.command()
@click.option("--images", default=2000, show_default=True, type=click.IntRange(2),
              help="training images to generate (cached)")
@click.option("--seed", default=TRAIN_SEED, show_default=True, type=int, help="training-data seed")
@click.option("--minutes", default=14.0, show_default=True, type=click.FloatRange(0, min_open=True),
              help="wall-clock budget of the optimisation loop")
@click.option("--out", type=click.Path(dir_okay=False), default=None,
              help="weights file [default: the shipped testbed/data/pidinet_tiny_sim.pt]")
@click.option("--eval-images", default=200, show_default=True, type=click.IntRange(1),
              help="held-out images scored after training")
def train(images, seed, minutes, out, eval_images):
    """Train PiDiNet Tiny; save weights and a JSON record beside them."""
    from testbed.perception import edge_train

    if seed == EVAL_SEED:
        raise click.UsageError(f"seed {EVAL_SEED} is the held-out evaluation seed")
    command = (f"testbed edges train --images {images} --seed {seed} --minutes {minutes:g}"
               f" --eval-images {eval_images}" + (f" --out {out}" if out else ""))
    edge_train.train(n_images=images, seed=seed, minutes=minutes,
                     out=out or edge_train.DEFAULT_OUT, eval_images=eval_images,
                     command=command, log=click.echo)


@edges.command("eval")
@click.option("--images", default=200, show_default=True, type=click.IntRange(1),
              help="held-out images to score")
@click.option("--seed", default=EVAL_SEED, show_default=True, type=int, help="held-out data seed")
@click.option("--weights", type=click.Path(exists=True, dir_okay=False), default=None,
              help="our weights [default: the shipped file]")
@click.option("--official", type=click.Path(exists=True, dir_okay=False), default=None,
              help="official table5_pidinet-tiny.pth [default: ../shared/pidinet/ if present]")
def eval_cmd(images, seed, weights, official):
    """ODS / OIS of our weights, of Canny at its best thresholds and of the official model."""
    from testbed.perception import edge_train
    from testbed.perception.pidinet import MissingWeightsError

    try:
        edge_train.evaluate(weights, images, seed, official=official, log=click.echo)
    except MissingWeightsError as e:
        raise click.ClickException(str(e)) from None


if __name__ == "__main__":   # python -m testbed.cli.edges_cmd, before the group is registered
    edges()
