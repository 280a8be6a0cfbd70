"""`testbed localize WORLD`: drive a fixed route and print the ATE table (EKF, odometry,
KISS-ICP) and the per-frame cost of each estimation stage. Heavy imports happen inside."""
from __future__ import annotations

import click

from testbed.cli.options import FiniteFloatRange


@click.command()
@click.argument("world", default="warehouse")
@click.option("--seeds", type=click.IntRange(min=1), default=5, show_default=True,
              help="run seeds 0..N-1")
@click.option("--route", "route_m", type=FiniteFloatRange(min=1.0), default=120.0,
              show_default=True, help="route length [m]")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="config override, e.g. noise.scale=0 (repeatable)")
@click.option("--out", type=click.Path(file_okay=False), default=None, show_default="not written",
              help="write localize.json and localize_traj.png (first seed) here")
def localize(world, seeds, route_m, overrides, out):
    """Localization benchmark: one robot drives a fixed route on its true pose; ATE and drift
    of EKF, odometry and ICP per seed and their median, and the per-frame stage costs."""
    from testbed import config, preflight
    from testbed.benchmarks.localize import run_localize

    for seed in range(seeds):   # every seed's world and the folder, before the first route runs
        preflight.check_world(config.load(world, overrides=list(overrides), seed=seed, robots=1))
    if out:
        preflight.check_out_dir(out)
    summary = run_localize(world, tuple(range(seeds)), list(overrides), out, route_m=route_m,
                           echo=click.echo)
    for path in summary.get("files", []):
        click.echo(f"wrote {path}")
