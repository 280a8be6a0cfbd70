"""The built-in channel and ns-3 on the same traffic: raw teams of 2, 4 and 6 and a semantic team
of 4 in the warehouse (ideal perception), each episode on both backends, read back from its
packets.parquet. Prints a Markdown table.

    python -m testbed.benchmarks.channels OUT [STEPS [SEED]]     # defaults: 60 steps, seed 0
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

CASES = (("raw", 2), ("raw", 4), ("raw", 6), ("semantic", 4))
BACKENDS = ("builtin", "ns3")


def packet_figures(path: Path) -> dict:
    """Delivered fraction of the copies sent, latency (due - queued) of the delivered ones in
    steps, the scheduler's drops and the channel's lost copies."""
    p = pq.read_table(path).to_pydict()
    copies = [(o, d - q) for o, d, q, r in zip(p["outcome"], p["due"], p["queued"], p["receiver"]) if r >= 0]
    lat = np.array([lag for o, lag in copies if o == "delivered"], float)
    return {"delivered": len(lat) / max(len(copies), 1),
            "latency_median": float(np.median(lat)) if len(lat) else float("nan"),
            "latency_p95": float(np.percentile(lat, 95)) if len(lat) else float("nan"),
            "queue_drops": sum(r < 0 for r in p["receiver"]), "lost": len(copies) - len(lat)}


def run_case(out: Path, mode: str, robots: int, backend: str, steps: int, seed: int) -> dict:
    from testbed import config
    from testbed.runner import run_to_dir

    cfg = config.load("warehouse", overrides=["perception.mode=ideal", f"run.max_steps={steps}",
                                              f"channel.backend={backend}"], mode=mode, robots=robots, seed=seed)
    folder = out / f"{mode}{robots}_{backend}"
    t0 = time.perf_counter()
    m = run_to_dir(cfg, folder, plot=False)
    return {**packet_figures(folder / "packets.parquet"), "targets": f"{m['targets_delivered']}/{m['targets_total']}",
            "steps": m["steps"], "wall_s": time.perf_counter() - t0}


def main(argv: list[str]) -> None:
    if not 1 <= len(argv) <= 3 or not all(a.isdigit() and int(a) > 0 for a in argv[1:2]) \
            or not all(a.isdigit() for a in argv[2:]):
        print("usage: python -m testbed.benchmarks.channels OUT [STEPS [SEED]] (STEPS > 0, SEED >= 0)",
              file=sys.stderr)
        sys.exit(2)
    from testbed.comms.ns3_channel import PIP_HINT, available
    from testbed.errors import ConfigError
    from testbed.preflight import check_out_dir

    try:
        check_out_dir(argv[0], "OUT")
    except ConfigError as e:
        print(f"channels: {e}", file=sys.stderr)
        sys.exit(2)
    if not available():
        print(f"channels: ns-3 is not installed: {PIP_HINT}", file=sys.stderr)
        sys.exit(2)
    out, steps, seed = Path(argv[0]), int(argv[1]) if len(argv) > 1 else 60, int(argv[2]) if len(argv) > 2 else 0
    print("| mode | robots | backend | delivered fraction | latency median [steps] | latency p95 [steps] "
          "| queue drops | copies lost | targets delivered | steps | wall [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for mode, robots in CASES:
        for backend in BACKENDS:
            f = run_case(out, mode, robots, backend, steps, seed)
            print(f"| {mode} | {robots} | {backend} | {f['delivered']:.3f} | {f['latency_median']:.0f} "
                  f"| {f['latency_p95']:.0f} | {f['queue_drops']} | {f['lost']} | {f['targets']} | {f['steps']} "
                  f"| {f['wall_s']:.1f} |", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
