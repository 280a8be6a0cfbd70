"""`testbed report`: one self-contained HTML page (figures embedded as PNG data URIs, no
external resources, no JavaScript) with each figure's PNG, PDF and numbers (CSV) written beside
it, from run folders (metrics.json) and sweep folders (results.parquet or runs/), one or several.
A run given twice (the same configuration and seed, e.g. a run folder and the sweep holding it)
is counted once, with a warning on the page and on stderr."""
from __future__ import annotations

import base64
import csv
import datetime as _dt
import html
import io
import json
import sys
from pathlib import Path
from typing import Any

import yaml

from testbed.config import ConfigError
from testbed.experiments.results import FAILED, read_json, read_run, read_table, write_atomic
from testbed.report import figures as F
from testbed.report import stats

# columns filled from a run's config.yaml when its row lacks them (single runs, failed runs,
# sweeps that did not vary them), so runs from different inputs can be compared; any
# parameter column of any input is filled the same way
FILL = {"world": "world.name", "mode": "run.mode", "robots": "run.robots", "seed": "run.seed",
        "noise.scale": "noise.scale", "channel.loss": "channel.loss", "channel.bmax_bits": "channel.bmax_bits"}
MAX_SNAPSHOTS = 48
SNAPSHOTS_PER_RUN = 3
COLUMN_PX = 960   # the page's text column; figures are drawn to fit it (figures.FIG_WIDTH_IN at DPI)


# ---------------------------------------------------------------- inputs

def _is_run(d: Path) -> bool:
    return (d / "metrics.json").is_file() or (d / FAILED).is_file()


def _config(run_dir: Path) -> dict:
    try:
        return yaml.safe_load((run_dir / "config.yaml").read_text()) or {}
    except (OSError, yaml.YAMLError):
        return {}


def _identity(row: dict, run_dir: Path) -> str:
    """What makes two runs the same run: the whole effective config (seed included), else,
    without a config.yaml, the folder itself (a run given twice)."""
    cfg = _config(run_dir)
    if cfg:
        return json.dumps(cfg, sort_keys=True, default=str)
    return str(Path(run_dir).resolve())


def _fill(row: dict, run_dir: Path, keys: dict[str, str]) -> dict:
    cfg = _config(run_dir)
    for col, key in keys.items():
        if row.get(col) is None:
            node: Any = cfg
            for k in key.split("."):
                node = node.get(k) if isinstance(node, dict) else None
            row[col] = node
    return {**row, "run_dir": str(run_dir)}


def _readable_run(d: Path) -> Path:
    """A run folder named on the command line whose metrics.json does not parse is refused."""
    metrics = d / "metrics.json"
    if metrics.exists() and read_json(metrics) is None:
        raise ConfigError(f"{metrics}: unreadable (truncated or not a JSON object): the run is unfinished")
    return d


def _table_rows(path: Path) -> list[dict]:
    try:
        rows = read_table(path)
    except (OSError, ValueError) as e:   # pyarrow: ArrowInvalid (a ValueError) or OSError
        raise ConfigError(f"{path}: unreadable Parquet table ({' '.join(str(e).split())[:100]})") from None
    if any(r.get("id") is None for r in rows):
        raise ConfigError(f"{path}: not a sweep's results table (a row has no id)")
    return rows


def load_rows(dirs: list[str | Path]) -> tuple[list[dict], list[dict]]:
    """Rows (one per run, with run_dir) and the inputs they came from, each with its provenance
    and the runs of it left out as duplicates ("duplicates": [(left out, the one kept)])."""
    rows, sources, seen = [], [], {}
    for d in map(Path, dirs):
        if _is_run(d):
            found = [(read_run(_readable_run(d)), d)]
        elif (d / "results.parquet").is_file():
            found = [(r, d / "runs" / str(r["id"])) for r in _table_rows(d / "results.parquet")]
        elif (d / "runs").is_dir():
            found = [(read_run(r), r) for r in sorted((d / "runs").iterdir()) if r.is_dir()]
        else:
            raise ConfigError(f"{d}: neither a run folder (metrics.json) nor a sweep folder "
                              "(results.parquet or runs/)")
        source = {"path": str(d), "kind": "run" if _is_run(d) else "sweep", "runs": len(found),
                  "meta": read_json(d / "meta.json") or {}, "provenance": _provenance([r for r, _ in found]),
                  "duplicates": []}
        sources.append(source)
        for row, run_dir in found:
            key = _identity(row, run_dir)
            if key in seen:
                source["duplicates"].append((str(run_dir), seen[key]))
                continue
            seen[key] = str(run_dir)
            rows.append((row, run_dir))
    # a parameter one sweep varied is read from the config of runs that did not set it
    keys = {**FILL, **{c: c for row, _ in rows for c in row if F.is_param(c)}}
    return [_fill(row, run_dir, keys) for row, run_dir in rows], sources


def _provenance(rows: list[dict]) -> dict[str, str]:
    """The provenance columns of an input's rows (metrics.json "provenance"), each value once."""
    out = {}
    for col in sorted({k for r in rows for k in r if k.startswith("provenance.")}):
        found = sorted({str(r[col]) for r in rows if r.get(col) is not None})
        if col == "provenance.date_utc" and len(found) > 1:
            found = [f"{found[0]} – {found[-1]}"]
        out[col.removeprefix("provenance.")] = ", ".join(found)
    return out


# ---------------------------------------------------------------- page parts

def _save(fig, fmt: str) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=F.DPI)   # no tight bbox: the width stays FIG_WIDTH_IN
    return buf.getvalue()


def _csv(numbers: list[dict]) -> str:
    columns = list(dict.fromkeys(k for n in numbers for k in n))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(numbers)
    return buf.getvalue()


def _img(data: bytes, alt: str, cls: str = "") -> str:
    return (f'<img{f" class={cls}" if cls else ""} alt="{html.escape(alt)}" src="data:image/png;base64,'
            f'{base64.b64encode(data).decode()}">')


def _table(head: list[str], body: list[list[Any]]) -> str:
    th = "".join(f"<th>{html.escape(str(h))}</th>" for h in head)
    tr = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in line) + "</tr>" for line in body)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{tr}</tbody></table>"


def _spread(vs: list[float]) -> str:
    """The figures' statistic: median [interval] (testbed.report.stats)."""
    return stats.text(stats.summarize(vs))


def _configurations(rows: list[dict]) -> tuple[list[str], list[tuple[tuple, list[dict]]]]:
    """The columns that name a configuration, and the rows grouped by them (sorted)."""
    keys = ["world", "mode", "robots"] + [k for k in F.params(rows) if k != "robots"]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(F.hashable(r.get(k)) for k in keys), []).append(r)
    return keys, sorted(groups.items(), key=lambda kv: [str(x) for x in kv[0]])


def _named(key: tuple) -> list:
    return ["—" if v is None else v for v in key]


def summary_table(rows: list[dict]) -> str:
    """One line per configuration: runs finished and failed, median [interval] over seeds."""
    keys, groups = _configurations(rows)
    body = []
    for key, rs in groups:
        good = F.ok(rs)
        body.append([*_named(key), len(good), len(rs) - len(good),
                     _spread(F.values(good, "steps")), _spread(F.values(good, "comm_bits", 1e-6)),
                     _spread(F.values(good, "distance_m")), _spread(F.values(good, "targets_delivered"))])
    head = keys + ["ok", "failed", "steps", "comm [Mb]", "distance [m]", "delivered"]
    return _table(head, body)


# scored against ground truth by each run (metrics.json); shown where some run has them
QUALITY_METRICS = [("ate_ekf_m", "ATE EKF [m]"), ("position_fix_error_median_m", "position fix error [m]"),
                   ("anchor_error_m", "anchor error [m]"),
                   ("anchor_error_fitted_m", "anchor error, fitted [m]"),
                   ("object_error_mission_m", "object error, mission [m]"),
                   ("max_duplicate_lifetime_steps", "longest duplicate [steps]"),
                   ("duplicate_pursuits", "duplicate pursuits"), ("status_regressions", "status regressions"),
                   ("edge_iou", "edge IoU")]


def quality_table(rows: list[dict]) -> str | None:
    """Localization and shared-scene quality per configuration, median [interval] over the
    finished runs; None when no run has any of these metrics (e.g. ideal oracle runs only)."""
    good = F.ok(rows)
    shown = [(m, h) for m, h in QUALITY_METRICS if F.values(good, m)]
    if not shown:
        return None
    keys, groups = _configurations(good)
    body = [[*_named(key), *(_spread(F.values(rs, m)) for m, _ in shown)] for key, rs in groups]
    return _table(keys + [h for _, h in shown], body)


# the channel as each run saw it (packets.parquet summed up in metrics.json): column prefix,
# header, and what a run that logged its packets (has latencies) but no such entry counts as
CHANNEL_METRICS = [("comm_latency_steps.", "latency, {} [steps]", None), ("comm_dropped.", "dropped at queue: {}", 0),
                   ("comm_lost.", "lost on air: {}", 0)]


def channel_table(rows: list[dict]) -> str | None:
    """Latency by message kind, drops at the queue and losses on the channel per configuration,
    median [interval] over the finished runs; None when no run logged its packets."""
    logged = [r for r in F.ok(rows) if any(k.startswith("comm_latency_steps.") and F.num(v) for k, v in r.items())]
    columns = [(key, head.format(key[len(prefix):]), default) for prefix, head, default in CHANNEL_METRICS
               for key in sorted({k for r in logged for k, v in r.items() if k.startswith(prefix) and F.num(v)})]
    if not columns:
        return None
    keys, groups = _configurations(logged)
    body = [[*_named(key), *(_spread(_with_default(rs, k, default)) for k, _, default in columns)]
            for key, rs in groups]
    return _table(keys + [h for _, h, _ in columns], body)


def _with_default(rows: list[dict], key: str, default) -> list:
    """The rows' values of key; a row without one counts as default, or is left out if None."""
    vs = [r.get(key) if F.num(r.get(key)) else default for r in rows]
    return [v for v in vs if v is not None]


def has_paper_runs(rows: list[dict]) -> bool:
    """Finished warehouse runs of the paper's modes at one of its team sizes: the paper table
    compares like with like only then."""
    return any(r.get("world") == "warehouse" and r.get("mode") in F.PAPER_MODES and r.get("robots") in F.PAPER
               for r in F.ok(rows))


def paper_section(rows: list[dict]) -> str:
    table = F.paper_table(rows)
    columns = F.paper_columns(table)
    body = [[F.fmt(r[k], k) for k, _ in columns] for r in table]
    return _table([h for _, h in columns], body)


def _snapshot_step(p: Path) -> tuple[int, str]:
    step = p.stem.removeprefix("scene_")
    return (int(step), p.name) if step.isdigit() else (-1, p.name)


def _spaced(paths: list[Path], n: int) -> list[Path]:
    """At most n of the paths, evenly spaced, the first and the last included."""
    if len(paths) <= n:
        return paths
    return [paths[round(i * (len(paths) - 1) / (n - 1))] for i in range(n)]


def _snapshots(rows: list[dict]) -> list[tuple[str, bytes]]:
    """Scene snapshots (scene_<step>.png, written by the run): a few per run, at most
    MAX_SNAPSHOTS in all."""
    shots = []
    for r in rows:
        found = sorted(Path(r["run_dir"]).glob("scene_*.png"), key=_snapshot_step)
        for p in _spaced(found, SNAPSHOTS_PER_RUN):
            shots.append((f"{Path(r['run_dir']).name} / {p.name}", p.read_bytes()))
    return shots[:MAX_SNAPSHOTS]


STYLE = f"""
body{{font-family:system-ui,sans-serif;margin:2em auto;max-width:{COLUMN_PX}px;padding:0 1em;color:#222;font-size:16px}}
h1{{font-size:1.5em}} h2{{font-size:1.2em;margin-top:2em;border-bottom:1px solid #ccc}}
.wide{{overflow-x:auto}} table{{border-collapse:collapse;font-size:.85em;margin:.5em 0}}
td,th{{border:1px solid #ccc;padding:.2em .5em}} th{{background:#f3f3f3}}
img{{max-width:100%;display:block;margin:.5em 0}} figure{{margin:1em 0}}
figcaption,.note{{color:#555;font-size:.85em}} .warn{{color:#a40;font-weight:bold}}
.snap{{display:inline-block;width:49%;vertical-align:top}}
"""


def _inputs(sources: list[dict]) -> str:
    """Each input with the provenance of its runs (metrics.json), else of the sweep (meta.json)."""
    def cell(s: dict, key: str, meta_key: str | None = None) -> str:
        return s["provenance"].get(key) or (s["meta"].get(meta_key) if meta_key else None) or "—"

    columns = []
    for s in sources:
        packages = ", ".join(f"{k.removeprefix('packages.')} {v}" for k, v in s["provenance"].items()
                             if k.startswith("packages."))
        commit = cell(s, "git_commit", "git_commit")
        dirty = s["provenance"].get("git_dirty")
        columns.append([s["path"], s["kind"], s["runs"], cell(s, "testbed_version", "version"),
                        commit + (" (uncommitted changes)" if dirty and "True" in dirty else ""),
                        cell(s, "date_utc", "date"), cell(s, "python"), packages or "—", cell(s, "cpu")])
    # one column per input, one line per field: long values (commits, package lists) stay readable
    fields = ["path", "kind", "runs", "testbed version", "git commit", "date (UTC)", "Python", "packages", "CPU"]
    return _table(["", *(f"input {i + 1}" for i in range(len(sources)))],
                  [[f, *(c[i] for c in columns)] for i, f in enumerate(fields)])


def _sentence(text: str) -> str:
    return text[:1].upper() + text[1:]


def duplicate_warning(sources: list[dict]) -> str | None:
    dups = [d for s in sources for d in s["duplicates"]]
    if not dups:
        return None
    shown = "; ".join(f"{a} (given twice)" if a == b else f"{a} (same as {b})" for a, b in dups[:5]) + ("; ..." if len(dups) > 5 else "")
    return (f"{len(dups)} run{'s' if len(dups) > 1 else ''} given more than once (the same configuration and "
            f"seed) counted once: {shown}")


def build(dirs: list[str | Path], out: str | Path) -> Path:
    """Write OUT/index.html and beside it each figure as PNG, PDF and CSV (its numbers);
    returns the page's path."""
    rows, sources = load_rows(dirs)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    parts: list[str] = []
    warning = duplicate_warning(sources)
    if warning:
        print(f"warning: {warning}", file=sys.stderr)
        parts.append(f"<p class=warn>Warning: {html.escape(warning)}</p>")

    def figure(name: str, title: str, made, caption: str) -> None:
        if made is None:
            return
        import matplotlib.pyplot as plt

        data = _save(made.fig, "png")
        write_atomic(out / f"{name}.png", data)
        write_atomic(out / f"{name}.pdf", _save(made.fig, "pdf"))
        write_atomic(out / f"{name}.csv", _csv(made.numbers))
        plt.close(made.fig)
        parts.append(f"<h2>{html.escape(title)}</h2><figure>{_img(data, title, 'fig')}"
                     f"<figcaption>{html.escape(caption)} Numbers: {name}.csv; vector: {name}.pdf."
                     "</figcaption></figure>")

    good = F.ok(rows)
    method = html.escape(stats.METHOD_TEXT)   # the statistic of every table and figure
    parts.append(f"<h2>Runs</h2><p class=note>{_sentence(method)}.</p><div class=wide>{summary_table(rows)}</div>")
    quality = quality_table(rows)
    if quality:
        parts.append("<h2>Localization and scene quality</h2><p class=note>Scored against ground truth "
                     "at the end of each run (the object error and the duplicates over the whole run); "
                     f"{method}.</p><div class=wide>{quality}</div>")
    channel = channel_table(rows)
    if channel:
        parts.append("<h2>Channel</h2><p class=note>From each run's packets.parquet: steps from queueing a "
                     "message to its arrival (median over the copies delivered), messages the scheduler "
                     "dropped before sending, packet copies lost on the air; "
                     f"{method}.</p><div class=wide>{channel}</div>")
    if has_paper_runs(rows):
        parts.append("<h2>Beside the paper</h2><p class=note>Paper: Xue et al., headline numbers (warehouse). "
                     "Ours: median over seeds of the warehouse runs; ratio = raw / semantic.</p>"
                     f"<div class=wide>{paper_section(rows)}</div>")
    figure("bars", "Communication, completion and distance", F.bars(good),
           f"{_sentence(stats.METHOD_TEXT)}; bars: medians, whiskers: the interval, "
           "numbers above: runs. Communication on a log axis where the modes are decades apart (a mode that sends "
           "nothing has no bar; oracle's channel is not counted).")
    figure("trajectories", "Trajectories", F.trajectories(good),
           "True robot paths on the same seed (same world) for each mode, at the parameters in the title; "
           "squares are targets, green the depot.")
    figure("progress", "Discovered and delivered over time", F.progress_curves(good),
           "Cumulative targets discovered (dashed) and delivered (solid), median over seeds; the grey line: "
           "targets in the world.")
    figure("channel_load", "Channel load", F.channel_load(good),
           "Bits on the air in each step (every packet counted once), median over seeds, from each run's "
           "packets.parquet; dotted: the channel's capacity B_max.")
    for key in F.sensitivity_keys(rows):
        figure(f"sensitivity_{key}", f"Sensitivity: {F.SENSITIVITY_KEYS[key]}", F.sensitivity(good, key),
               f"{_sentence(stats.METHOD_TEXT)}, clipped to each metric's range; "
               "the number beside a point: its runs. A panel is shown where some run has the metric.")
    shots = _snapshots(good)
    if shots:
        parts.append("<h2>Scene snapshots</h2>" + "".join(
            f'<figure class=snap>{_img(data, name)}<figcaption>{html.escape(name)}</figcaption></figure>'
            for name, data in shots))
    failed = [r for r in rows if r.get("status") == "failed"]
    if failed:
        parts.append("<h2>Failed runs</h2>" + _table(["run", "error"], [[r["id"], r.get("error")] for r in failed]))
    parts.append(f"<h2>Inputs</h2><div class=wide>{_inputs(sources)}</div>")

    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    page = (f"<!DOCTYPE html><html lang=en><head><meta charset=utf-8><title>testbed report</title>"
            f'<link rel="icon" href="data:,"><style>{STYLE}</style></head><body>'
            f"<h1>testbed report</h1><p class=note>{len(rows)} runs ({len(good)} finished), written {stamp}</p>"
            + "".join(parts) + "</body></html>\n")
    write_atomic(out / "index.html", page)
    return out / "index.html"
