"""`testbed localize WORLD`: drive a fixed route and print the ATE table (EKF, odometry,
KISS-ICP) and the per-frame cost of each estimation stage. Heavy imports happen inside."""
from __future__ import annotations

import click


@click.command()
@click.argument("world", default="warehouse")
@click.option("--seeds", type=int, default=5, help="seeds 0..N-1")
@click.option("--route", "route_m", type=float, default=120.0, help="route length [m]")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE")
@click.option("--out", type=click.Path(), default=None, help="write localize.json and a trajectory plot here")
def localize(world, seeds, route_m, overrides, out):
    """Localization benchmark: ATE of EKF, odometry and ICP on a fixed route."""
    from testbed.estimation.localize_bench import run_localize

    run_localize(world, tuple(range(seeds)), overrides, out, route_m=route_m, echo=click.echo)
