"""Run one episode into a folder: config.yaml first, then trace, entity log, plots (the
trajectories and the scene snapshots, scene_<step>.png), and metrics.json last,
each written to a temporary name and renamed, so an interrupted run never leaves a
half-written metrics file (a folder without metrics.json is an unfinished run)."""
from __future__ import annotations

import json
import os
from pathlib import Path

from testbed import config as config_mod
from testbed.config import Config


def write_atomic(path: Path, text: str) -> None:
    tmp = Path(str(path) + ".part")
    tmp.write_text(text)
    os.replace(tmp, path)


def run_to_dir(cfg: Config, out: Path, progress=None, plot: bool = True) -> dict:
    from testbed.sim.quiet import quiet_stdout

    with quiet_stdout():  # pybullet prints its build time on import
        from testbed.episode import Episode

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stale = out / "metrics.json"
    if stale.exists():
        stale.unlink()  # this folder is being rerun: its old result no longer describes it
    write_atomic(out / "config.yaml", config_mod.dump(cfg))
    result = Episode(cfg, progress=progress, stream_dir=out).run()   # trace and entity log streamed
    result.trace.write(out / "trace.parquet")   # their last rows, and the files renamed into place
    result.extras["entities"].write(out / "entities.parquet")
    if result.extras["packets"] is not None:   # semantic and raw modes: every packet
        result.extras["packets"].write(out / "packets.parquet")
    else:                                      # no radio: a file from an earlier run would mislead
        (out / "packets.parquet").unlink(missing_ok=True)
    if plot:
        from testbed.report.plots import trajectory_plot
        from testbed.report.scene_plot import draw_snapshots

        trajectory_plot(result, out / "trajectories.png")
        draw_snapshots(result.extras["snapshots"], result.layout, out)
    write_atomic(out / "metrics.json", json.dumps(result.metrics, indent=2, sort_keys=False) + "\n")
    return result.metrics
