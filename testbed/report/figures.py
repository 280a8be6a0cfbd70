"""The report's figures and the numbers behind them, from table rows (one per run; see
testbed.report.html.load_rows). Every figure shows the median over seeds with the interval of
testbed.report.stats (bootstrap from n = 5 on, min-max below, clipped to the metric's range),
never one seed, and returns its numbers too (written beside it as CSV). Parameters that a
figure does not put on an axis are held at one value (the one nearest the config default), so
a point never mixes noise levels or loss rates.

Sizes: every figure is FIG_WIDTH_IN wide at DPI, which fits the page's column (html.COLUMN_PX)
without scaling, and every text is at least 10 pt, so the figures read at 100 % zoom."""
from __future__ import annotations

import math
import statistics
from collections import Counter
from dataclasses import dataclass, field
from functools import lru_cache, wraps
from pathlib import Path
from typing import Any, NamedTuple

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from testbed import config  # noqa: E402
from testbed.config import MODES, ConfigError  # noqa: E402
from testbed.report.stats import summarize  # noqa: E402

MODE_COLOURS = {"semantic": "#1f77b4", "raw": "#d62728", "oracle": "#2ca02c", "none": "#7f7f7f"}
DPI = 100
FIG_WIDTH_IN = 9.4          # 940 px at DPI: inside the page's 960 px column, so shown 1:1
PANEL_HEIGHT_IN = 2.7
STYLE = {"font.size": 10, "axes.titlesize": 10, "axes.labelsize": 10, "xtick.labelsize": 10,
         "ytick.labelsize": 10, "legend.fontsize": 10, "figure.titlesize": 11}
NONNEG, FRACTION = (0.0, None), (0.0, 1.0)


class Metric(NamedTuple):
    key: str
    label: str              # axis label, with the unit
    scale: float            # stored value x scale = the shown unit
    bounds: tuple[float | None, float | None]


COMM = ("comm_bits", "communication [Mb]", 1e-6)
BAR_METRICS = [COMM, ("steps", "completion [steps]", 1.0), ("distance_m", "travelled distance [m]", 1.0)]
# the sensitivity panels: the mission, then localization and the shared scene's quality
SENSITIVITY_METRICS = [Metric(k, label, scale, NONNEG) for k, label, scale in BAR_METRICS] + [
    Metric("targets_delivered", "targets delivered", 1.0, NONNEG),
    Metric("ate_ekf_m", "pose error, ATE of the EKF [m]", 1.0, NONNEG),
    Metric("position_fix_error_median_m", "position-fix error, median [m]", 1.0, NONNEG),
    Metric("anchor_error_m", "anchor error [m]", 1.0, NONNEG),
    Metric("object_error_mission_m", "object error over the run [m]", 1.0, NONNEG),
    Metric("detection_median_error_m", "detection error, median [m]", 1.0, NONNEG),
    Metric("detection_recall_3m", "detection recall within 3 m", 1.0, FRACTION),
    Metric("duplicate_entities", "duplicate entities at the end", 1.0, NONNEG),
    Metric("max_duplicate_lifetime_steps", "longest duplicate [steps]", 1.0, NONNEG),
]
SENSITIVITY_KEYS = {"noise.scale": "noise scale [x nominal]", "channel.loss": "packet loss probability",
                    "channel.bmax_bits": "capacity B_max [bit/step]", "robots": "team size [robots]"}
# the paper's headline numbers (Xue et al.): robots -> mode -> (Mb, steps, distance m)
PAPER = {4: {"raw": (205.2, 370, 2334), "semantic": (5.4, 324, 2307)},
         6: {"raw": (858.6, 1054, 9141), "semantic": (4.0, 281, 3030)}}
PAPER_MODES = ("raw", "semantic")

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


# ---------------------------------------------------------------- drawing helpers

@dataclass
class Figure:
    """A matplotlib figure and the numbers it shows, one dict per point or curve sample."""
    fig: Any
    numbers: list[dict] = field(default_factory=list)


def styled(fn):
    """Build the figure with the report's fonts (at least 10 pt)."""
    @wraps(fn)
    def inner(*args, **kwargs):
        with plt.rc_context(STYLE):
            return fn(*args, **kwargs)
    return inner


def _grid(n: int, ncols: int = 3, height: float = PANEL_HEIGHT_IN, extra_in: float = 0.8, **kw):
    """A figure FIG_WIDTH_IN wide with n panels in rows of ncols; the unused panels removed."""
    ncols = min(ncols, n)
    nrows = math.ceil(n / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(FIG_WIDTH_IN, nrows * height + extra_in), squeeze=False,
                             dpi=DPI, layout="constrained", **kw)
    flat = list(axes.flat)
    for ax in flat[n:]:
        ax.remove()
    return fig, flat[:n]


def _legend(fig, modes: list[str]) -> None:
    fig.legend(handles=[Line2D([], [], color=MODE_COLOURS.get(m, "k"), marker="o", label=m) for m in modes],
               loc="outside lower center", ncol=len(modes), frameon=False)


def _title(fig, text: str, notes: list[str]) -> None:
    fig.suptitle(text + (f"\n(held at {', '.join(notes)})" if notes else ""), x=0.01, ha="left")


def _point(metric: Metric, mode: str, summary, **where) -> dict:
    return {"metric": metric.key, "label": metric.label, "mode": mode, **where, "n": summary.n,
            "median": summary.median, "lo": summary.lo, "hi": summary.hi, "interval": summary.method}


# ---------------------------------------------------------------- figures

@styled
def bars(rows: list[dict]) -> Figure | None:
    """Communication (log), completion steps and distance per mode and team size: median bars
    with the interval as whiskers, n above each bar."""
    rows, notes = baseline(ok(rows), {"robots"})
    modes, teams = modes_in(rows), sorted({r["robots"] for r in rows if num(r.get("robots"))})
    if not modes or not teams:
        return None
    fig, axes = _grid(len(BAR_METRICS), height=3.0)
    out = Figure(fig)
    width = 0.8 / len(modes)
    for ax, (key, label, scale) in zip(axes, BAR_METRICS):
        metric = Metric(key, label, scale, NONNEG)
        for j, mode in enumerate(modes):
            for i, n in enumerate(teams):
                vs = values(rows, key, scale, mode=mode, robots=n)
                if key == COMM[0]:
                    vs = [v for v in vs if v > 0]  # nothing sent (mode none) has no place on a log axis
                s = summarize(vs, metric.bounds)
                if s is None:
                    continue
                x = i + (j - (len(modes) - 1) / 2) * width
                ax.bar(x, s.median, width, color=MODE_COLOURS.get(mode, "k"))
                ax.errorbar(x, s.median, yerr=[[s.median - s.lo], [s.hi - s.median]], fmt="none", ecolor="k",
                            capsize=3, lw=1)
                ax.annotate(f"{s.n}", (x, s.hi), xytext=(0, 2), textcoords="offset points", ha="center",
                            va="bottom")
                out.numbers.append(_point(metric, mode, s, robots=n))
        ax.set_xticks(range(len(teams)), [str(n) for n in teams])
        ax.set_xlabel("team size [robots]")
        ax.set_ylabel(label)
        if key == COMM[0]:
            shown = [p["median"] for p in out.numbers if p["metric"] == key]
            if shown and max(shown) > 10 * min(shown):   # modes decades apart: a log axis
                ax.set_yscale("log")
            elif not shown:
                ax.text(0.5, 0.5, "no bits counted\n(oracle: unmetered,\nnone: 0)", ha="center",
                        va="center", transform=ax.transAxes, color="#555")
        ax.grid(axis="y", alpha=0.3)
        ax.margins(y=0.12)
    _legend(fig, modes)
    _title(fig, "median over seeds, whiskers: interval, numbers: runs", notes)
    return out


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


def _trace(run_dir: Path, columns: list[str]) -> dict[str, np.ndarray]:
    import pyarrow.parquet as pq

    t = pq.read_table(run_dir / "trace.parquet", columns=columns)
    return {c: t.column(c).to_numpy() for c in columns}


def _held(r: dict) -> str:
    """The parameters a run was made with that studies vary, for a trajectory's title."""
    shown = [f"{k}={r[k]}" for k in SENSITIVITY_KEYS if k != "robots" and r.get(k) is not None]
    return ", ".join(shown)


@styled
def trajectories(rows: list[dict]) -> Figure | None:
    """True trajectories of one run per mode (same seed, same world) over the layout, with the
    configuration they show."""
    from testbed.report.plots import draw_layout
    from testbed.sim import layout_file

    runs, layouts = [], []
    for r in pick_trajectory_runs(rows):
        if not (Path(r["run_dir"]) / "trace.parquet").is_file():
            continue
        try:
            layouts.append(layout_file.of_run(Path(r["run_dir"]))[0])
        except (OSError, ConfigError):  # no config.yaml, or one this version no longer reads
            continue
        runs.append(r)
    if not runs:
        return None
    w, h = layouts[0].size
    team = max(r["robots"] for r in runs)
    legend_in = 0.3 * math.ceil(team / 6) + 0.1
    panel_w = FIG_WIDTH_IN / len(runs)
    fig, axes = plt.subplots(1, len(runs), figsize=(FIG_WIDTH_IN, (panel_w - 0.6) * h / w + 1.4 + legend_in),
                             squeeze=False, dpi=DPI, layout="constrained")
    out = Figure(fig)
    for ax, r, layout in zip(axes[0], runs, layouts):
        draw_layout(ax, layout)
        tr = _trace(Path(r["run_dir"]), ["robot", "x_true", "y_true"])
        for i in np.unique(tr["robot"]):
            sel = tr["robot"] == i
            ax.plot(tr["x_true"][sel], tr["y_true"][sel], lw=1.1, color=f"C{i % 10}", label=f"robot {i}")
        ax.set_title(f"{r['mode']}, {r['robots']} robots, seed {r['seed']}\n"
                     f"{r.get('targets_delivered')}/{r.get('targets_total')} delivered in {r.get('steps')} steps")
        out.numbers.append({"run_dir": r["run_dir"], "mode": r["mode"], "robots": r["robots"], "seed": r["seed"],
                            **{k: r.get(k) for k in SENSITIVITY_KEYS if k != "robots"},
                            "steps": r.get("steps"), "targets_delivered": r.get("targets_delivered")})
    robots = [Line2D([], [], color=f"C{i % 10}", label=f"robot {i}") for i in range(team)]
    fig.legend(handles=robots, loc="outside lower center", ncol=min(team, 6), frameon=False)
    held = _held(runs[0])
    fig.suptitle("true paths" + (f" at {held}" if held else ""), x=0.01, ha="left")
    return out


def _counts(run_dir: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    tr = _trace(run_dir, ["step", "robot", "discovered", "delivered"])
    sel = tr["robot"] == tr["robot"].min()  # the counts are team-wide: one robot's rows suffice
    return tr["step"][sel], tr["discovered"][sel], tr["delivered"][sel]


def _pad(a: np.ndarray, n: int) -> np.ndarray:
    return np.concatenate([a, np.full(n - len(a), a[-1] if len(a) else 0)])


def _team_panels(rows: list[dict], filename: str):
    """The finished runs that have run_dir/filename, held at one value of every varied parameter
    but the team size, and a figure with one panel per team size: (rows, notes, Figure,
    [(axes, robots)]); None without such runs."""
    rows, notes = baseline([r for r in ok(rows) if r.get("run_dir")
                            and (Path(r["run_dir"]) / filename).is_file()], {"robots"})
    teams = sorted({r["robots"] for r in rows})
    if not teams:
        return None
    fig, axes = _grid(len(teams), height=3.0, sharey=True)
    return rows, notes, Figure(fig), list(zip(axes, teams))


def _finish_panels(out: Figure, panels, rows: list[dict], ylabel: str, title: str, notes) -> Figure:
    """Titles, axis labels and grids of _team_panels' panels, the mode legend and the figure title."""
    for ax, n in panels:
        ax.set_title(f"{n} robots")
        ax.set_xlabel("step")
        ax.grid(alpha=0.3)
    for ax, _ in panels[::3]:
        ax.set_ylabel(ylabel)
    _legend(out.fig, modes_in(rows))
    _title(out.fig, title, notes)
    return out


@styled
def progress_curves(rows: list[dict]) -> Figure | None:
    """Cumulative discovered (dashed) and delivered (solid) targets over time, median over seeds."""
    found = _team_panels(rows, "trace.parquet")
    if found is None:
        return None
    rows, notes, out, panels = found
    for ax, n in panels:
        for mode in modes_in([r for r in rows if r["robots"] == n]):
            curves = [_counts(Path(r["run_dir"])) for r in rows if r["robots"] == n and r["mode"] == mode]
            curves = [c for c in curves if len(c[0])]
            if not curves:
                continue
            length = max(len(c[0]) for c in curves)
            steps = np.arange(length) + min(c[0][0] for c in curves)
            colour = MODE_COLOURS.get(mode, "k")
            med = {}
            for k, style, name in ((1, "--", "discovered"), (2, "-", "delivered")):
                med[name] = np.median([_pad(c[k], length) for c in curves], axis=0)
                ax.plot(steps, med[name], style, color=colour)
            out.numbers += [{"robots": n, "mode": mode, "step": int(s), "runs": len(curves),
                             "discovered_median": float(a), "delivered_median": float(b)}
                            for s, a, b in zip(steps, med["discovered"], med["delivered"])]
        totals = values([r for r in rows if r["robots"] == n], "targets_total")
        if totals:
            ax.axhline(max(totals), color="k", lw=0.6, alpha=0.5)
    return _finish_panels(out, panels, rows, "targets",
                          "cumulative targets (dashed: discovered, solid: delivered), median over seeds", notes)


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


@styled
def channel_load(rows: list[dict]) -> Figure | None:
    """Bits on the air per step, median over seeds, per mode and team size (log axis), with
    the channel's capacity B_max: raw streams fill it, semantic updates come in bursts."""
    found = _team_panels(rows, "packets.parquet")
    if found is None:
        return None
    rows, notes, out, panels = found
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
            out.numbers += [{"robots": n, "mode": mode, "step": s + 1, "runs": len(loads), "bits_median": float(b)}
                            for s, b in enumerate(median[:end])]
        caps = {r.get("channel.bmax_bits") for r in team}
        if len(caps) == 1 and num(next(iter(caps))):
            ax.axhline(next(iter(caps)), color="k", lw=0.8, ls=":", label="B_max")
        ax.set_yscale("log")
    return _finish_panels(out, panels, rows, "bits on the air per step [bit]",
                          "channel load, median over seeds (dotted: B_max)", notes)


def sensitivity_keys(rows: list[dict]) -> list[str]:
    varied = params(ok(rows))
    return [k for k in SENSITIVITY_KEYS if k in varied]


def _dodge(xs: list[float], j: int, modes: int, log: bool) -> list[float]:
    """x positions of mode j's points, shifted a little so that the modes' intervals do not hide
    each other (the numbers keep the true x)."""
    off = (j - (modes - 1) / 2) * 0.012
    if log:
        return [x * 10 ** off for x in xs]
    span = (max(xs) - min(xs)) or 1.0
    return [x + off * span for x in xs]


def _span(xs: list[float], log: bool) -> tuple[float, float]:
    """x limits with a margin of a tenth of the range on each side (a factor on a log axis)."""
    lo, hi = min(xs), max(xs)
    if log:
        pad = (hi / lo) ** 0.1 if hi > lo else 2.0
        return lo / pad, hi * pad
    pad = 0.1 * (hi - lo) if hi > lo else 0.5
    return lo - pad, hi + pad


@styled
def sensitivity(rows: list[dict], key: str) -> Figure | None:
    """One panel per metric that some run has (the mission, localization, the shared scene)
    against one varied parameter, per mode: the median over seeds with its interval, n beside
    each point."""
    rows, notes = baseline([r for r in ok(rows) if num(r.get(key))], {key})
    metrics = [m for m in SENSITIVITY_METRICS if values(rows, m.key)]
    if not metrics or len({r[key] for r in rows}) < 2:
        return None
    fig, axes = _grid(len(metrics))
    out = Figure(fig)
    modes = modes_in(rows)
    log_x = key == "channel.bmax_bits"
    for ax, metric in zip(axes, metrics):
        vs = values(rows, metric.key)
        log = metric.key == COMM[0] and min(vs) > 0 and max(vs) > 10 * min(vs)   # modes decades apart
        for j, mode in enumerate(modes):
            pts = [(x, s) for x in sorted({r[key] for r in rows if r["mode"] == mode})
                   if (s := summarize(values(rows, metric.key, metric.scale, mode=mode, **{key: x}), metric.bounds))]
            if not pts:
                continue
            xs = _dodge([p[0] for p in pts], j, len(modes), log_x)
            med = np.array([s.median for _, s in pts])
            err = [med - np.array([s.lo for _, s in pts]), np.array([s.hi for _, s in pts]) - med]
            colour = MODE_COLOURS.get(mode, "k")
            ax.errorbar(xs, med, yerr=err, fmt="o-", color=colour, ms=4, lw=1.2, capsize=3)
            for x, (x0, s) in zip(xs, pts):
                ax.annotate(str(s.n), (x, s.median), xytext=(4, 2), textcoords="offset points", color=colour)
                out.numbers.append(_point(metric, mode, s, **{key: x0}))
        if log:   # whole decades, so that the axis has labelled ticks
            ax.set_yscale("log")
            shown = [v * metric.scale for v in vs]
            ax.set_ylim(10 ** math.floor(math.log10(min(shown))), 10 ** math.ceil(math.log10(max(shown))))
        if log_x:
            ax.set_xscale("log")
        every_x = sorted({r[key] for r in rows})
        ax.set_xlim(*_span(every_x, log_x))   # every panel spans the whole study, whichever mode has points
        if key == "robots":
            ax.set_xticks(every_x)
        if metric.bounds == FRACTION:
            ax.set_ylim(-0.02, 1.02)
        elif not log:   # the floor (0) in view; the intervals never reach below it
            ax.set_ylim(bottom=-0.02 * ax.get_ylim()[1])
        counts = metric.bounds != FRACTION and all(float(v * metric.scale).is_integer() for v in vs)
        if counts and not log:   # whole-number ticks, 0 and 1 at least
            ax.yaxis.set_major_locator(MaxNLocator(integer=True))
            if max(vs) < 1:
                ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel(SENSITIVITY_KEYS[key])
        ax.set_ylabel(metric.label)
        ax.grid(alpha=0.3)
    _legend(fig, modes)
    _title(fig, f"sensitivity to {key}: median over seeds, bars: interval, numbers: runs per point", notes)
    return out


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
