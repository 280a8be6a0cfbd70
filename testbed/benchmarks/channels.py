"""The built-in channel and ns-3 on the same traffic: each case (mode, team size) in the
warehouse with ideal perception, one whole episode per backend and seed, read back from its
packets.parquet and metrics.json. Prints a Markdown table, one row per case and backend
(seeds pooled: copies over all of them, steps as the median).

    python -m testbed.benchmarks.channels --out DIR [--cases raw:2,raw:4,raw:6,raw:8,semantic:6]
                                          [--seeds 0,1] [--steps N] [--set KEY=VALUE ...]

A run whose folder (DIR/<mode><robots>_<backend>_seed<seed>) has metrics.json is read, not
run again: an interrupted table resumes, and several processes may fill one DIR with
different --cases before one prints it all.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

DEFAULT_CASES = "raw:2,raw:4,raw:6,raw:8,semantic:6"
BACKENDS = ("builtin", "ns3")
SHOWN_REASONS = 4      # the most frequent loss/drop reasons named per row; the rest summed


def parse_cases(text: str) -> list[tuple[str, int]]:
    """'raw:2,semantic:6' -> [('raw', 2), ('semantic', 6)]."""
    out = []
    for item in text.split(","):
        mode, _, n = item.strip().partition(":")
        if mode not in ("raw", "semantic") or not n.isdigit() or not 1 <= int(n) <= 12:
            raise ValueError(f"a case is MODE:ROBOTS with MODE raw or semantic and 1-12 robots, got {item!r}")
        out.append((mode, int(n)))
    return out


def parse_seeds(text: str) -> list[int]:
    """'0,1,2' -> [0, 1, 2]."""
    items = [s.strip() for s in text.split(",")]
    if not items or not all(s.isdigit() for s in items) or len(set(items)) < len(items):
        raise ValueError(f"seeds are distinct non-negative integers, comma-separated, got {text!r}")
    return [int(s) for s in items]


def packet_figures(paths: list[Path]) -> dict:
    """Over the copies sent (rows with a receiver): the delivered fraction; the latency (due -
    queued) of the delivered ones in steps; the copies lost on the channel and the messages
    the scheduler dropped, both by reason."""
    lat, copies, reasons = [], 0, Counter()
    for path in paths:
        p = pq.read_table(path, columns=["receiver", "outcome", "due", "queued"]).to_pydict()
        for r, o, d, q in zip(p["receiver"], p["outcome"], p["due"], p["queued"]):
            if r < 0:
                reasons[o] += 1                 # dropped:<why>, one row per message
                continue
            copies += 1
            if o == "delivered":
                lat.append(d - q)
            else:
                reasons[o] += 1
    lat = np.array(lat, float)
    pct = (lambda q: float(np.percentile(lat, q))) if len(lat) else (lambda q: float("nan"))
    return {"copies": copies, "delivered": len(lat) / max(copies, 1), "latency_median": pct(50),
            "latency_p95": pct(95), "reasons": reasons,
            "lost": sum(v for k, v in reasons.items() if not k.startswith("dropped:")),
            "dropped": sum(v for k, v in reasons.items() if k.startswith("dropped:"))}


def reasons_text(reasons: Counter) -> str:
    if not reasons:
        return "none"
    top = reasons.most_common(SHOWN_REASONS)
    rest = sum(reasons.values()) - sum(v for _, v in top)
    words = [f"{k.split(':', 1)[1]} {v}" for k, v in top] + ([f"other {rest}"] if rest else [])
    return ", ".join(words)


def run_case(out: Path, mode: str, robots: int, backend: str, seed: int, steps: int | None,
             overrides: list[str]) -> tuple[Path, dict, float]:
    """One episode (or the finished one already in its folder): folder, metrics, wall [s] (the
    episode's own, from metrics.json, for a finished one)."""
    import json

    from testbed import config
    from testbed.runner import run_to_dir

    folder = out / f"{mode}{robots}_{backend}_seed{seed}"
    if (folder / "metrics.json").is_file():
        metrics = json.loads((folder / "metrics.json").read_text())
        return folder, metrics, float(metrics.get("wall_s", float("nan")))
    extra = [f"run.max_steps={steps}"] if steps else []
    cfg = config.load("warehouse", overrides=["perception.mode=ideal", f"channel.backend={backend}",
                                              *extra, *overrides], mode=mode, robots=robots, seed=seed)
    t0 = time.perf_counter()
    metrics = run_to_dir(cfg, folder, plot=False)
    return folder, metrics, time.perf_counter() - t0


HEADER = ("| mode | robots | backend | seeds | copies | delivered fraction | latency median [steps / s] "
          "| latency p95 [steps / s] | lost on the channel | dropped at the queue | losses and drops by reason "
          "| targets delivered | mission steps | wall [s] |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")


def row(mode: str, robots: int, backend: str, seeds: list[int], runs: list[tuple[Path, dict, float]],
        step_s: float) -> str:
    f = packet_figures([folder / "packets.parquet" for folder, _, _ in runs])
    targets = "+".join(f"{m['targets_delivered']}/{m['targets_total']}" for _, m, _ in runs)
    steps = statistics.median(m["steps"] for _, m, _ in runs)
    walls = [w for _, _, w in runs if w == w]
    wall = f"{sum(walls):.0f}" if walls else "—"
    lat = lambda v: f"{v:.0f} / {v * step_s:.1f}"     # noqa: E731
    return (f"| {mode} | {robots} | {backend} | {','.join(map(str, seeds))} | {f['copies']} | {f['delivered']:.3f} | {lat(f['latency_median'])} "
            f"| {lat(f['latency_p95'])} | {f['lost']} | {f['dropped']} | {reasons_text(f['reasons'])} "
            f"| {targets} | {steps:g} | {wall} |")


def parse_args(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m testbed.benchmarks.channels", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="folder of the runs (resumed if it holds some)")
    ap.add_argument("--cases", default=DEFAULT_CASES, help=f"MODE:ROBOTS,... (default {DEFAULT_CASES})")
    ap.add_argument("--seeds", default="0", help="comma-separated seeds (default 0)")
    ap.add_argument("--steps", type=int, default=None, help="step limit (default: the world's, a whole mission)")
    ap.add_argument("--backends", default=",".join(BACKENDS), help="builtin,ns3 (default both)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="a config key set on every run (repeatable)")
    ap.error = lambda msg: ap.exit(2, f"channels: {msg}\n")     # one line, not the usage too
    args = ap.parse_args(argv)
    try:
        args.cases, args.seeds = parse_cases(args.cases), parse_seeds(args.seeds)
        args.backends = [b.strip() for b in args.backends.split(",")]
        if not args.backends or any(b not in BACKENDS for b in args.backends):
            raise ValueError(f"--backends: builtin and/or ns3, got {','.join(args.backends)}")
        if args.steps is not None and args.steps < 1:
            raise ValueError("--steps must be at least 1")
    except ValueError as e:
        ap.exit(2, f"channels: {e}\n")
    return args


def main(argv: list[str]) -> None:
    args = parse_args(argv)
    from testbed import config
    from testbed.comms.ns3_channel import PIP_HINT, available
    from testbed.errors import ConfigError
    from testbed.preflight import check_out_dir

    try:
        check_out_dir(args.out, "--out")
        cfg = config.load("warehouse", overrides=["channel.backend=ns3", *args.overrides])   # the --set keys valid
    except ConfigError as e:
        print(f"channels: {e}", file=sys.stderr)
        sys.exit(2)
    if "ns3" in args.backends and not available():
        print(f"channels: ns-3 is not installed: {PIP_HINT}", file=sys.stderr)
        sys.exit(2)
    out = Path(args.out)
    print(HEADER, flush=True)
    for mode, robots in args.cases:
        for backend in args.backends:
            runs = [run_case(out, mode, robots, backend, s, args.steps, args.overrides) for s in args.seeds]
            print(row(mode, robots, backend, args.seeds, runs, cfg.rates.step_s), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
