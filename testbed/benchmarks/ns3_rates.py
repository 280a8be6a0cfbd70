"""The table of a sweep over a channel setting (the ns3-rates preset by default): per value
of KEY and mode, over the seeds: the median mission steps, the targets delivered, the median
bits sent, and from the runs' packets.parquet (copies pooled) the delivered fraction, the
latency and what was lost. Prints Markdown.

    python -m testbed.benchmarks.ns3_rates SWEEP_DIR [KEY]     # KEY: channel.ns3_rate
"""
from __future__ import annotations

import statistics
import sys
from collections import defaultdict
from pathlib import Path

from testbed.benchmarks.channels import packet_figures, reasons_text
from testbed.experiments.results import read_run, run_status

DEFAULT_KEY = "channel.ns3_rate"
HEADER = ("| {key} | mode | seeds | mission steps (median) | targets delivered | Mbit sent (median) "
          "| delivered fraction | latency median / p95 [steps] | lost on the channel | losses by reason |\n"
          "|---|---|---|---|---|---|---|---|---|---|")


def table(sweep_dir: Path, key: str = DEFAULT_KEY) -> str:
    groups = defaultdict(list)
    for run_dir in sorted((sweep_dir / "runs").iterdir()):
        if run_status(run_dir) == "ok":
            r = read_run(run_dir)
            groups[(str(r.get(key)), r["mode"])].append((run_dir, r))
    lines = [HEADER.format(key=key)]
    for (value, mode), runs in sorted(groups.items()):
        f = packet_figures([d / "packets.parquet" for d, _ in runs])
        rows = [r for _, r in runs]
        lines.append(
            f"| {value} | {mode} | {len(rows)} | {statistics.median(r['steps'] for r in rows):g} "
            f"| {'+'.join(str(r['targets_delivered']) for r in rows)} of {rows[0]['targets_total']} each "
            f"| {statistics.median(r['comm_bits'] for r in rows) / 1e6:.2f} | {f['delivered']:.3f} "
            f"| {f['latency_median']:.0f} / {f['latency_p95']:.0f} | {f['lost']} | {reasons_text(f['reasons'])} |")
    return "\n".join(lines)


def main(argv: list[str]) -> None:
    if not 1 <= len(argv) <= 2 or not (Path(argv[0]) / "runs").is_dir():
        print("usage: python -m testbed.benchmarks.ns3_rates SWEEP_DIR [KEY] (a sweep folder, with runs/)",
              file=sys.stderr)
        sys.exit(2)
    print(table(Path(argv[0]), argv[1] if len(argv) > 1 else DEFAULT_KEY))


if __name__ == "__main__":
    main(sys.argv[1:])
