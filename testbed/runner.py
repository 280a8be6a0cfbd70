"""Run one episode into a folder: config.yaml and layout.json first, then trace, entity log, packet
log (and, recorded, episode.rrd), plots (the trajectories and the scene snapshots,
scene_<step>.png), and metrics.json last, each written to a temporary name and renamed, so an
interrupted run never leaves a half-written metrics file (a folder without metrics.json is an
unfinished run)."""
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


def write_logs(result, out: Path) -> list[str]:
    """Finish the logs an episode streamed into out (their last rows, then each file renamed
    into place): trace, entity log, and in semantic and raw mode the packet log; a packet log
    left there by an earlier run without a radio is removed. Returns the file names written."""
    result.trace.write(out / "trace.parquet")
    result.extras["entities"].write(out / "entities.parquet")
    names = ["trace.parquet", "entities.parquet"]
    if result.extras["packets"] is not None:
        result.extras["packets"].write(out / "packets.parquet")
        names.append("packets.parquet")
    else:
        (out / "packets.parquet").unlink(missing_ok=True)
    return names


def run_to_dir(cfg: Config, out: Path, progress=None, plot: bool = True, record: bool = False) -> dict:
    """record: also write episode.rrd, a Rerun recording of the episode (testbed/viz/record.py)."""
    from testbed import preflight
    from testbed.sim import layout_file
    from testbed.sim.quiet import quiet_stdout

    preflight.check_run(cfg, out)   # a world or folder it cannot use fails before anything is written

    with quiet_stdout():  # pybullet prints its build time on import
        from testbed.episode import Episode

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stale = out / "metrics.json"
    if stale.exists():
        stale.unlink()  # this folder is being rerun: its old result no longer describes it
    write_atomic(out / "config.yaml", config_mod.dump(cfg))
    from testbed.viz.record import RRD_FILE, Recorder

    recorder = Recorder(out / RRD_FILE, cfg) if record else None
    if not record:
        (out / RRD_FILE).unlink(missing_ok=True)   # an earlier recording no longer describes this folder
    episode = Episode(cfg, progress=progress, stream_dir=out, observer=recorder)
    layout_file.write(out / layout_file.LAYOUT_FILE, episode.layout, cfg.world.models)
    try:
        result = episode.run()   # trace and entity log streamed
    finally:
        if recorder is not None:
            recorder.close()
    write_logs(result, out)
    if plot:
        from testbed.report.plots import trajectory_plot
        from testbed.report.scene_plot import draw_snapshots

        trajectory_plot(result, out / "trajectories.png", held=f"noise.scale={cfg.noise.scale}, "
                        f"channel.loss={cfg.channel.loss}, channel.bmax_bits={cfg.channel.bmax_bits}")
        draw_snapshots(result.extras["snapshots"], result.layout, out)
    from testbed.provenance import provenance

    result.metrics["provenance"] = provenance()   # version, commit, date, packages, CPU
    write_atomic(out / "metrics.json", json.dumps(result.metrics, indent=2, sort_keys=False) + "\n")
    return result.metrics
