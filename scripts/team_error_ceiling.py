"""How far could cooperative localization cut the pose error of a sweep's runs, at best?

Reads every run's trace.parquet under SWEEP/runs and compares, per run, the RMS position
error of the robots' own estimates with the error each robot would have if it carried the
team's mean error at every step (perfect registration between frames, every robot's frame
averaged with everyone's), and the same mean weighted by each filter's own variance. No
estimator can do better than the first with the information it has, so a check that asks
for a larger cut than this ratio cannot be met by sharing frames alone.

    python scripts/team_error_ceiling.py SWEEP_FOLDER
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from testbed.estimation.ate import ate_rmse


def run_ceiling(trace_file: Path) -> tuple[float, float, float]:
    """(own, team-mean, variance-weighted team-mean) ATE [m], all by the project's ate_rmse:
    the team-mean trajectories are the true ones plus, at each step, the robots' mean error."""
    t = pq.read_table(trace_file, columns=["step", "x_true", "y_true", "x_est", "y_est",
                                           "sd_x_est", "sd_y_est"]).to_pydict()
    true = np.column_stack([t["x_true"], t["y_true"]])
    err = np.column_stack([t["x_est"], t["y_est"]]) - true
    weight = 1.0 / (np.square(t["sd_x_est"]) + np.square(t["sd_y_est"]) + 1e-6)
    _, at = np.unique(t["step"], return_inverse=True)     # each row's step

    def step_mean(w):
        return np.column_stack([np.bincount(at, w * err[:, k]) for k in (0, 1)]) / np.bincount(at, w)[:, None]

    mean, weighted = step_mean(np.ones(len(err))), step_mean(weight)
    return ate_rmse(true, true + err), ate_rmse(true, true + mean[at]), ate_rmse(true, true + weighted[at])


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python scripts/team_error_ceiling.py SWEEP_FOLDER", file=sys.stderr)
        return 2
    traces = sorted(Path(argv[0]).glob("runs/*/trace.parquet"))
    if not traces:
        print(f"error: no runs/*/trace.parquet under {argv[0]}", file=sys.stderr)
        return 1
    ratios = []
    for f in traces:
        own, mean, weighted = run_ceiling(f)
        ratios.append((mean / own, weighted / own))
        print(f"{f.parent.name:40s} own {own:.3f} m  team mean {mean:.3f} m ({mean / own:.2f}x)  "
              f"variance-weighted {weighted:.3f} m ({weighted / own:.2f}x)")
    med = np.median(ratios, axis=0)
    print(f"median over {len(traces)} runs: team mean {med[0]:.2f}x, variance-weighted {med[1]:.2f}x of own error")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
