"""The report's figures and the numbers behind them, from table rows (one per run; see
testbed.report.html.load_rows). Every figure shows the median or mean over seeds with its
spread, never one seed. Parameters that a figure does not put on an axis are held at one value
(the one nearest the config default), so a bar never mixes noise levels or loss rates."""
from __future__ import annotations

import math
import statistics
from collections import Counter
from functools import lru_cache
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from testbed import config  # noqa: E402
from testbed.config import MODES, ConfigError  # noqa: E402

MODE_COLOURS = {"semantic": "#1f77b4", "raw": "#d62728", "oracle": "#2ca02c", "none": "#7f7f7f"}
# metric, axis label, scale to the shown unit
COMM = ("comm_bits", "communication [Mb]", 1e-6)
BAR_METRICS = [COMM, ("steps", "completion [steps]", 1.0), ("distance_m", "travelled distance [m]", 1.0)]
CURVE_METRICS = BAR_METRICS + [("targets_delivered", "targets delivered", 1.0),
                               ("ate_ekf_m", "pose error ATE (EKF) [m]", 1.0)]
SENSITIVITY_KEYS = {"noise.scale": "noise scale", "channel.loss": "packet loss probability",
                    "channel.bmax_bits": "channel capacity B_max [bits/step]", "robots": "team size"}
# the paper's headline numbers (Xue et al.): robots -> mode -> (Mb, steps, distance m)
PAPER = {4: {"raw": (205.2, 370, 2334), "semantic": (5.4, 324, 2307)},
         6: {"raw": (858.6, 1054, 9141), "semantic": (4.0, 281, 3030)}}
# row columns that describe the run rather than a parameter of it
RUN_COLUMNS = {"run.mode", "run.seed", "run.robots"}


# ---------------------------------------------------------------- rows

def num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def ok(rows: list[dict]) -> list[dict]:
    return [r for r in rows if r.get("status", "ok") == "ok"]


def modes_in(rows: list[dict]) -> list[str]:
    present = {r.get("mode") for r in rows}
    return [m for m in MODES if m in present] + sorted(str(m) for m in present - set(MODES) - {None})


@lru_cache(maxsize=None)
def is_param(column: str) -> bool:
    if "." not in column or column in RUN_COLUMNS:
        return False
    try:
        config.parse_override(f"{column}=0")
        return True
    except ConfigError:
        return False


@lru_cache(maxsize=None)
def default_of(key: str) -> Any:
    node: Any = config.Config()
    for k in ("run.robots" if key == "robots" else key).split("."):
        node = getattr(node, k, None)
    return node


def params(rows: list[dict]) -> list[str]:
    """Config keys that vary across the rows (team size as 'robots')."""
    cols = dict.fromkeys(["robots"] + [c for r in rows for c in r if is_param(c)])
    return [c for c in cols if len({hashable(r.get(c)) for r in rows if r.get(c) is not None}) > 1]


def hashable(v):
    """Lists (a config value that is a tuple, read back from YAML) as tuples, to group by them."""
    return tuple(v) if isinstance(v, list) else v


def baseline(rows: list[dict], free: set[str]) -> tuple[list[dict], list[str]]:
    """Hold every varied parameter outside `free` at one value: the one most runs share, ties
    broken by nearness to the config default (noise.scale 1, channel.loss 0, ...). Returns the
    rows and 'key=value' notes."""
    notes = []
    for key in params(rows):
        if key in free:
            continue
        default = default_of(key)
        count = Counter(hashable(r.get(key)) for r in rows)
        near = (lambda v: -abs(v - default)) if num(default) and all(num(v) for v in count) else (lambda v: 0)
        keep = max(sorted(count, key=str), key=lambda v: (count[v], near(v)))
        rows = [r for r in rows if hashable(r.get(key)) == keep]
        notes.append(f"{key}={keep}")
    return rows, notes


def values(rows: list[dict], metric: str, scale: float = 1.0, **match) -> list[float]:
    return [r[metric] * scale for r in rows
            if num(r.get(metric)) and all(r.get(k) == v for k, v in match.items())]


def mean_ci(xs: list[float]) -> tuple[float, float, float]:
    """Mean and its 95% Student-t confidence interval."""
    from scipy import stats

    m = float(np.mean(xs))
    if len(xs) < 2:
        return m, m, m
    half = float(stats.t.ppf(0.975, len(xs) - 1) * np.std(xs, ddof=1) / math.sqrt(len(xs)))
    return m, m - half, m + half


def _legend(fig, modes: list[str]) -> None:
    fig.legend(handles=[Patch(color=MODE_COLOURS.get(m, "k"), label=m) for m in modes],
               loc="lower center", ncol=len(modes), fontsize=8, frameon=False)


def _title(fig, text: str, notes: list[str]) -> None:
    fig.suptitle(text + (f"  ({', '.join(notes)})" if notes else ""), fontsize=10, x=0.02, ha="left")


# ---------------------------------------------------------------- figures

def bars(rows: list[dict]):
    """Communication (log), completion steps and distance per mode and team size: median bars,
    min-max whiskers over seeds."""
    rows, notes = baseline(ok(rows), {"robots"})
    modes, teams = modes_in(rows), sorted({r["robots"] for r in rows if num(r.get("robots"))})
    if not modes or not teams:
        return None
    fig, axes = plt.subplots(1, len(BAR_METRICS), figsize=(4.2 * len(BAR_METRICS), 3.6))
    width = 0.8 / len(modes)
    for ax, (metric, label, scale) in zip(axes, BAR_METRICS):
        for j, mode in enumerate(modes):
            for i, n in enumerate(teams):
                vs = values(rows, metric, scale, mode=mode, robots=n)
                if metric == COMM[0]:
                    vs = [v for v in vs if v > 0]  # nothing sent (mode none) has no place on a log axis
                if not vs:
                    continue
                x, med = i + (j - (len(modes) - 1) / 2) * width, statistics.median(vs)
                ax.bar(x, med, width, color=MODE_COLOURS.get(mode, "k"))
                ax.errorbar(x, med, yerr=[[med - min(vs)], [max(vs) - med]], fmt="none", ecolor="k",
                            capsize=3, lw=1)
        ax.set_xticks(range(len(teams)), [f"{n} robots" for n in teams])
        ax.set_ylabel(label)
        if metric == COMM[0]:
            if ax.has_data():
                ax.set_yscale("log")
            else:
                ax.text(0.5, 0.5, "no bits counted\n(oracle: unmetered, none: 0)", ha="center",
                        va="center", transform=ax.transAxes, color="#555")
        ax.grid(axis="y", alpha=0.3)
    _legend(fig, modes)
    _title(fig, "median over seeds, whiskers min-max", notes)
    fig.tight_layout(rect=(0, 0.07, 1, 0.93))
    return fig


def pick_trajectory_runs(rows: list[dict]) -> list[dict]:
    """Semantic and raw (else the first two modes) on the same seed and team, largest team first."""
    rows, _ = baseline([r for r in ok(rows) if r.get("run_dir")], {"robots"})
    present = modes_in(rows)
    want = ["semantic", "raw"] if {"semantic", "raw"} <= set(present) else present[:2]
    for n in sorted({r["robots"] for r in rows}, reverse=True):
        by_mode = [{r["seed"]: r for r in rows if r["mode"] == m and r["robots"] == n} for m in want]
        common = set.intersection(*(set(b) for b in by_mode)) if by_mode else set()
        if common:
            seed = min(common)
            return [b[seed] for b in by_mode]
    return [next(r for r in rows if r["mode"] == m) for m in want]


def _layout(run_dir: Path):
    """The world layout of a run: its layout.json, or for a run made before the file, regenerated
    exactly as the episode made it from its seed."""
    from testbed.episode import Seeds
    from testbed.sim import layout as layout_mod
    from testbed.sim import layout_file

    if (run_dir / layout_file.LAYOUT_FILE).exists():
        return layout_file.read(run_dir / layout_file.LAYOUT_FILE)[0]
    cfg = config.validate(config.read_yaml(run_dir / "config.yaml"))
    return layout_mod.generate(cfg.world, cfg.run.robots, Seeds.split(cfg.run.seed, cfg.run.robots).world)


def _trace(run_dir: Path, columns: list[str]) -> dict[str, np.ndarray]:
    import pyarrow.parquet as pq

    t = pq.read_table(run_dir / "trace.parquet", columns=columns)
    return {c: t.column(c).to_numpy() for c in columns}


def trajectories(rows: list[dict]):
    """True trajectories of one run per mode (same seed, same world) over the layout."""
    from testbed.report.plots import draw_layout

    runs, layouts = [], []
    for r in pick_trajectory_runs(rows):
        if not (Path(r["run_dir"]) / "trace.parquet").is_file():
            continue
        try:
            layouts.append(_layout(Path(r["run_dir"])))
        except (OSError, ConfigError):  # no config.yaml, or one this version no longer reads
            continue
        runs.append(r)
    if not runs:
        return None
    w, h = layouts[0].size
    fig, axes = plt.subplots(1, len(runs), figsize=(6.5 * len(runs), 6.5 * h / w + 0.8), squeeze=False)
    for ax, r, layout in zip(axes[0], runs, layouts):
        draw_layout(ax, layout)
        tr = _trace(Path(r["run_dir"]), ["robot", "x_true", "y_true"])
        for i in np.unique(tr["robot"]):
            sel = tr["robot"] == i
            ax.plot(tr["x_true"][sel], tr["y_true"][sel], lw=1.1, label=f"robot {i}")
        ax.set_title(f"{r['mode']} · {r['robots']} robots · seed {r['seed']} · "
                     f"{r.get('targets_delivered')}/{r.get('targets_total')} delivered in {r.get('steps')} steps",
                     fontsize=9)
        ax.legend(loc="upper right", fontsize=7, ncol=2)
    fig.tight_layout()
    return fig


def _counts(run_dir: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    tr = _trace(run_dir, ["step", "robot", "discovered", "delivered"])
    sel = tr["robot"] == tr["robot"].min()  # the counts are team-wide: one robot's rows suffice
    return tr["step"][sel], tr["discovered"][sel], tr["delivered"][sel]


def _pad(a: np.ndarray, n: int) -> np.ndarray:
    return np.concatenate([a, np.full(n - len(a), a[-1] if len(a) else 0)])


def _team_panels(rows: list[dict], filename: str):
    """The finished runs that have run_dir/filename, held at one value of every varied parameter
    but the team size, and a figure with one panel per team size: (rows, notes, figure,
    [(axes, robots)]); None without such runs."""
    rows, notes = baseline([r for r in ok(rows) if r.get("run_dir")
                            and (Path(r["run_dir"]) / filename).is_file()], {"robots"})
    teams = sorted({r["robots"] for r in rows})
    if not teams:
        return None
    fig, axes = plt.subplots(1, len(teams), figsize=(max(4.5 * len(teams), 7), 3.6),
                             squeeze=False, sharey=True)
    return rows, notes, fig, list(zip(axes[0], teams))


def _finish_panels(fig, panels, rows: list[dict], ylabel: str, title: str, notes):
    """Titles, axis labels and grids of _team_panels' panels, the mode legend and the figure title."""
    for ax, n in panels:
        ax.set_title(f"{n} robots", fontsize=9)
        ax.set_xlabel("step")
        ax.grid(alpha=0.3)
    panels[0][0].set_ylabel(ylabel)
    _legend(fig, modes_in(rows))
    _title(fig, title, notes)
    fig.tight_layout(rect=(0, 0.07, 1, 0.92))
    return fig


def progress_curves(rows: list[dict]):
    """Cumulative discovered (dashed) and delivered (solid) targets over time, median over seeds."""
    found = _team_panels(rows, "trace.parquet")
    if found is None:
        return None
    rows, notes, fig, panels = found
    for ax, n in panels:
        for mode in modes_in([r for r in rows if r["robots"] == n]):
            curves = [_counts(Path(r["run_dir"])) for r in rows if r["robots"] == n and r["mode"] == mode]
            curves = [c for c in curves if len(c[0])]
            if not curves:
                continue
            length = max(len(c[0]) for c in curves)
            steps = np.arange(length) + min(c[0][0] for c in curves)
            colour = MODE_COLOURS.get(mode, "k")
            for k, style in ((1, "--"), (2, "-")):
                ax.plot(steps, np.median([_pad(c[k], length) for c in curves], axis=0), style, color=colour)
        totals = values([r for r in rows if r["robots"] == n], "targets_total")
        if totals:
            ax.axhline(max(totals), color="k", lw=0.6, alpha=0.5)
    return _finish_panels(fig, panels, rows, "targets (dashed discovered, solid delivered)",
                          "cumulative targets, median over seeds", notes)


def _air_bits(run_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """Steps 1..last and the bits on the air in each (every packet once, not per receiver)."""
    import pyarrow.parquet as pq

    t = pq.read_table(run_dir / "packets.parquet", columns=["step", "receiver", "pid", "bits"])
    step, receiver, pid, bits = (t.column(c).to_numpy() for c in ("step", "receiver", "pid", "bits"))
    last = int(step.max()) if len(step) else 0
    on_air = receiver >= 0                                   # drop rows never went out
    _, first = np.unique(pid[on_air], return_index=True)     # a packet's first receiver row
    step, bits = step[on_air][first], bits[on_air][first]
    per_step = np.bincount(step, weights=bits, minlength=last + 1)[1:]
    return np.arange(1, last + 1), per_step


def channel_load(rows: list[dict]):
    """Bits on the air per step, median over seeds, per mode and team size (log axis), with
    the channel's capacity B_max: raw streams fill it, semantic updates come in bursts."""
    found = _team_panels(rows, "packets.parquet")
    if found is None:
        return None
    rows, notes, fig, panels = found
    for ax, n in panels:
        team = [r for r in rows if r["robots"] == n]
        for mode in modes_in(team):
            loads = [_air_bits(Path(r["run_dir"]))[1] for r in team if r["mode"] == mode]
            length = max(len(x) for x in loads)
            if not length:
                continue
            median = np.median([np.pad(x, (0, length - len(x))) for x in loads], axis=0)
            end = int(np.flatnonzero(median)[-1]) + 1 if median.any() else 0   # until most runs ended
            # a step with nothing on the air is drawn at 1 bit (the log axis has no 0)
            ax.plot(np.arange(1, end + 1), np.maximum(median[:end], 1.0), color=MODE_COLOURS.get(mode, "k"), lw=0.9)
        caps = {r.get("channel.bmax_bits") for r in team}
        if len(caps) == 1 and num(next(iter(caps))):
            ax.axhline(next(iter(caps)), color="k", lw=0.8, ls=":", label="B_max")
        ax.set_yscale("log")
    return _finish_panels(fig, panels, rows, "bits on the air per step",
                          "channel load, median over seeds (dotted: B_max)", notes)


def sensitivity_keys(rows: list[dict]) -> list[str]:
    varied = params(ok(rows))
    return [k for k in SENSITIVITY_KEYS if k in varied]


def sensitivity(rows: list[dict], key: str):
    """Metrics against one varied parameter, per mode: mean and 95% t interval over seeds."""
    rows, notes = baseline([r for r in ok(rows) if num(r.get(key))], {key})
    metrics = [m for m in CURVE_METRICS if values(rows, m[0])]
    if not metrics or len({r[key] for r in rows}) < 2:
        return None
    fig, axes = plt.subplots(1, len(metrics), figsize=(3.8 * len(metrics), 3.6), squeeze=False)
    for ax, (metric, label, scale) in zip(axes[0], metrics):
        log = metric == COMM[0] and all(v > 0 for v in values(rows, metric))
        for mode in modes_in(rows):
            xs = sorted({r[key] for r in rows if r["mode"] == mode})
            pts = [(x, mean_ci(vs)) for x in xs if (vs := values(rows, metric, scale, mode=mode, **{key: x}))]
            if not pts:
                continue
            x = [p[0] for p in pts]
            m, lo, hi = (np.array([p[1][i] for p in pts]) for i in range(3))
            colour = MODE_COLOURS.get(mode, "k")
            ax.plot(x, m, "o-", color=colour, ms=4)
            ax.fill_between(x, np.maximum(lo, m * 0.01) if log else lo, hi, color=colour, alpha=0.2)
        if log:
            ax.set_yscale("log")
        if key == "channel.bmax_bits":
            ax.set_xscale("log")
        if key == "robots":
            ax.set_xticks(sorted({r[key] for r in rows}))
        ax.set_xlabel(SENSITIVITY_KEYS[key])
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    _legend(fig, modes_in(rows))
    _title(fig, f"sensitivity to {key}: mean, 95% t interval over seeds", notes)
    fig.tight_layout(rect=(0, 0.07, 1, 0.9))
    return fig


# ---------------------------------------------------------------- the paper's numbers

BOUND_MODES = ("oracle", "none")   # the best and the worst any communication can do


def paper_table(rows: list[dict]) -> list[dict]:
    """Our medians over seeds beside the paper's headline numbers, with raw/semantic ratios;
    also the oracle and none medians (None where those modes were not run)."""
    rows, _ = baseline(ok(rows), {"robots"})
    if any(r.get("world") == "warehouse" for r in rows):
        rows = [r for r in rows if r.get("world") == "warehouse"]  # the paper's scene
    out = []
    for n, paper in PAPER.items():
        for i, (metric, label, scale) in enumerate(BAR_METRICS):
            ours = {m: values(rows, metric, scale, mode=m, robots=n) for m in ("raw", "semantic") + BOUND_MODES}
            med = {m: statistics.median(v) if v else None for m, v in ours.items()}
            out.append({
                "robots": n, "metric": label,
                "paper_raw": paper["raw"][i], "paper_semantic": paper["semantic"][i],
                "paper_ratio": paper["raw"][i] / paper["semantic"][i],
                "ours_raw": med["raw"], "ours_semantic": med["semantic"],
                "ours_ratio": med["raw"] / med["semantic"] if med["raw"] is not None and med["semantic"] else None,
                **{f"ours_{m}": med[m] for m in BOUND_MODES},
                "seeds": min(len(ours[m]) for m in ("raw", "semantic")),
            })
    return out


PAPER_COLUMNS = [("robots", "robots"), ("metric", "metric"), ("paper_raw", "paper raw"),
                 ("paper_semantic", "paper semantic"), ("paper_ratio", "paper raw/sem"),
                 ("ours_raw", "ours raw"), ("ours_semantic", "ours semantic"),
                 ("ours_ratio", "ours raw/sem"), ("seeds", "seeds")]


def paper_columns(table: list[dict]) -> list[tuple[str, str]]:
    """PAPER_COLUMNS, with ours oracle and ours none before the seeds where they were run."""
    bounds = [(f"ours_{m}", f"ours {m}") for m in BOUND_MODES
              if any(r.get(f"ours_{m}") is not None for r in table)]
    return PAPER_COLUMNS[:-1] + bounds + PAPER_COLUMNS[-1:]


def fmt(v: Any, key: str = "") -> str:
    if v is None:
        return "—"
    if key.endswith("ratio"):
        return f"{v:.2f}x"
    if isinstance(v, float):
        return f"{v:.1f}" if abs(v) < 1e5 else f"{v:.4g}"
    return str(v)


def paper_table_text(rows: list[dict]) -> str:
    rows = paper_table(rows)
    columns = paper_columns(rows)
    table = [[head for _, head in columns]] + [[fmt(r[k], k) for k, _ in columns] for r in rows]
    widths = [max(len(line[i]) for line in table) for i in range(len(columns))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(line, widths)).rstrip() for line in table)
