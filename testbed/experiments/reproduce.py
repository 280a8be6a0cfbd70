"""Reproduce the paper's headline comparison: run the `paper` preset (warehouse, 4 and 6
robots, semantic vs raw, the same seeds for both modes), write its report and return the table
of our medians beside the paper's numbers.

By default the robots perceive as the paper's do (`perception: ideal`: true pose, targets
from the segmentation); `perception="realistic"` runs the same comparison on estimated pose
and noisy sensing, which is this testbed's addition (and about ten times slower).

bounds=True also runs the `oracle` (unlimited, lossless, instant channel) and `none` (no radio)
modes on the same seeds: what any communication scheme can give at best and at worst. The
table then shows their medians beside raw and semantic.

overrides: config keys set on every run (`--set channel.backend=ns3` asks the question on
ns-3's 802.11); the keys the comparison itself varies (mode, robots, seed, perception) are
refused. The table's first line names the channel the runs used."""
from __future__ import annotations

import dataclasses
from pathlib import Path

from testbed import config
from testbed.config import ConfigError
from testbed.experiments import sweep

# set by the comparison itself (its grid, its seeds, the perception option)
FIXED_KEYS = ("run.mode", "run.robots", "run.seed", "perception.mode")


def parse_overrides(overrides) -> dict:
    """KEY=VALUE strings -> {full dotted key: value}; a key the comparison sets is refused."""
    out = {}
    for item in overrides:
        keys, value = config.parse_override(item)
        key = ".".join(keys)
        if key in FIXED_KEYS:
            option = "--perception" if key == "perception.mode" else "the comparison itself"
            raise ConfigError(f"reproduce --set {key}: set by {option}, not by --set")
        out[key] = value
    return out


def channel_line(cfg) -> str:
    """Which channel the runs used, in one line."""
    ch = cfg.channel
    if ch.backend == "ns3":
        return (f"channel: ns-3 {ch.ns3_standard} at {ch.ns3_rate}, {ch.ns3_mtu_bytes}-byte frames, "
                f"{ch.ns3_tx_dbm:g} dBm, {ch.ns3_propagation}")
    return f"channel: built-in, B_max {ch.bmax_bits} bits a step, loss {ch.loss:g}"


def reproduce(out: str | Path, workers: int | None = None, seeds: int | None = None,
              progress: bool = True, perception: str = "ideal",
              allow_other_code: bool = False, bounds: bool = False,
              overrides=()) -> tuple[dict, Path, str]:
    """Returns the sweep summary, the report page and the side-by-side table as text."""
    from testbed.report import figures, html

    spec = sweep.with_seeds(sweep.preset("paper"), seeds)
    grid = dict(spec.grid)
    if bounds:
        grid["run.mode"] = list(grid["run.mode"]) + [m for m in figures.BOUND_MODES if m not in grid["run.mode"]]
    base = {**spec.base, "perception.mode": perception, **parse_overrides(overrides)}
    spec = dataclasses.replace(spec, base=base, grid=grid)
    out = Path(out)
    summary = sweep.run_sweep(spec, out, workers=workers, progress=progress, allow_other_code=allow_other_code)
    line = channel_line(config.load(spec.world_path, overrides=sweep.points(spec)[0].params))
    page = html.build([out], out / "report")
    rows, _ = html.load_rows([out])
    return summary, page, f"{line}\n{figures.paper_table_text(rows)}"
