"""The table of sweeps over a channel setting (the ns3-rates preset by default): per value of
KEY (read from each run's config.yaml, so runs that left it at its default count too), team
size and mode, over the seeds: the median mission steps, the targets delivered, the median
bits sent, and from the runs' packets.parquet (copies pooled) the delivered fraction, the
latency and what was lost. Prints Markdown.

    python -m testbed.benchmarks.ns3_rates [--key channel.ns3_rate] [--robots N] [--seeds 0,1] SWEEP_DIR [SWEEP_DIR ...]
"""
from __future__ import annotations

import statistics
import sys
from collections import defaultdict
from pathlib import Path

import yaml

from testbed.benchmarks.channels import packet_figures, reasons_text
from testbed.comms.ns3_channel import rate_bps
from testbed.experiments.results import read_run, run_status

DEFAULT_KEY = "channel.ns3_rate"
HEADER = ("| {key} | robots | mode | seeds | mission steps (median) | targets delivered | Mbit sent (median) "
          "| delivered fraction | latency median / p95 [steps] | lost on the channel | losses by reason |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|")


def config_value(run_dir: Path, key: str):
    node = yaml.safe_load((run_dir / "config.yaml").read_text())
    for k in key.split("."):
        node = node.get(k) if isinstance(node, dict) else None
    return node


def _order(value: str):
    """ns-3 rate names by their bit rate, anything else as it sorts."""
    return (rate_bps(value), "") if "Rate" in value and value.endswith("Mbps") else (float("inf"), value)


def table(sweep_dirs: list[Path], key: str = DEFAULT_KEY, robots: int | None = None,
          seeds: set[int] | None = None) -> str:
    groups = defaultdict(list)
    for sweep_dir in sweep_dirs:
        for run_dir in sorted((sweep_dir / "runs").iterdir()):
            if run_status(run_dir) == "ok":
                r = read_run(run_dir)
                if (robots is not None and r["robots"] != robots) or (seeds is not None and r["seed"] not in seeds):
                    continue
                groups[(str(config_value(run_dir, key)), r["robots"], r["mode"])].append((run_dir, r))
    lines = [HEADER.format(key=key)]
    for (value, robots, mode), runs in sorted(groups.items(), key=lambda g: (_order(g[0][0]), g[0][1:])):
        f = packet_figures([d / "packets.parquet" for d, _ in runs if (d / "packets.parquet").is_file()])
        rows = [r for _, r in runs]
        lines.append(
            f"| {value} | {robots} | {mode} | {len(rows)} | {statistics.median(r['steps'] for r in rows):g} "
            f"| {'+'.join(str(r['targets_delivered']) for r in rows)} of {rows[0]['targets_total']} each "
            f"| {statistics.median(r['comm_bits'] or 0 for r in rows) / 1e6:.2f} | {f['delivered']:.3f} "
            f"| {f['latency_median']:.0f} / {f['latency_p95']:.0f} | {f['lost']} | {reasons_text(f['reasons'])} |")
    return "\n".join(lines)


def main(argv: list[str]) -> None:
    opts = {"--key": DEFAULT_KEY, "--robots": None, "--seeds": None}
    while argv[:1] and argv[0] in opts and len(argv) > 1:
        opts[argv[0]], argv = argv[1], argv[2:]
    robots, seeds = opts["--robots"], opts["--seeds"]
    if (not argv or not all((Path(a) / "runs").is_dir() for a in argv) or not (robots is None or robots.isdigit())
            or not (seeds is None or all(x.isdigit() for x in seeds.split(",")))):
        print("usage: python -m testbed.benchmarks.ns3_rates [--key KEY] [--robots N] [--seeds S,S] "
              "SWEEP_DIR [SWEEP_DIR ...] (sweep folders, with runs/)", file=sys.stderr)
        sys.exit(2)
    print(table([Path(a) for a in argv], opts["--key"], None if robots is None else int(robots),
                None if seeds is None else {int(x) for x in seeds.split(",")}))


if __name__ == "__main__":
    main(sys.argv[1:])
