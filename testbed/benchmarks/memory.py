"""`testbed bench memory`: does a long episode's memory stay bounded?

One episode runs for exactly `steps` steps (run.stop_when_done off, so it goes on after the
last delivery), with its trace and entity log streamed to a scratch folder as `testbed run`
does. Every `every` steps, at the baseline step and at the last step, the episode's progress
callback samples:
- the process's resident memory (RSS, /proc/self/statm; ru_maxrss where there is no /proc);
- with `trim`, RSS again after malloc_trim(0) and Arrow's release_unused() (`trim_allocators`),
  in all and its anonymous part (RssAnon: not the shared libraries' file-backed pages, which
  come in as code paths first run; the verdict is judged on it where /proc has it): glibc keeps
  freed memory from past peaks (fragmented arenas), and Arrow's mimalloc pool keeps what the
  Parquet writers once used, so raw RSS also moves with the largest temporaries so far;
  trimmed RSS is closer to what is live;
- with `heap`, the Python heap as tracemalloc counts it (slow: every allocation is traced,
  and tracemalloc's own bookkeeping inflates RSS), and at the end the allocation sites that
  grew most since the baseline;
- the sizes of the structures that could grow (`structure_sizes`), grouped as scene (bounded
  by voxel caps and the world's size), queues (bounded by the channel), output (grows by
  design: what the run writes or scores over) and other.

The verdict accounts for the growth after the baseline step (BASELINE_STEP, 100):
what the bounded scene structures grew (anchor voxels up to their caps, KISS-ICP maps within
their range) and what the output grew (a few bytes a row, by design), at BYTES per element
(with `trim`, the KISS-ICP maps' bytes a point are measured at the end by freeing them);
the rest must stay within TOLERANCE_MIB (the allocator moves RSS in pages and arenas). It also
gives the slope over the second half of the run: a bounded process levels off.
"""
from __future__ import annotations

import os
import resource
import sys
import time

from testbed import config

BASELINE_STEP = 100        # no growth allowed after the first 100 steps (warm-up: maps and queues fill)
TOLERANCE_MIB = 16.0       # growth allowed beyond what the structures account for (allocator slack)
TOP_SITES = 12             # allocation sites listed with heap=True
# Estimated bytes per element of the structures that grow, for the accounting in the verdict.
# Anchor maps are counted exactly, by their arrays' bytes (scene_anchor_bytes: the fused map
# also keeps a variance sum per source robot); references: key, position, variance.
# KISS-ICP 1.3's voxel hash map, measured in a fresh process: ~180 B a voxel (hash slot, point
# vector) and ~48 B a point.
# Python rows: a pointer per column plus the floats they hold; a key tuple in a set ~150 B.
# A channel record (a dataclass with each receiver's outcome, six robots): 577 B by tracemalloc.
# Snapshots are counted exactly.
BYTES = {"scene_anchor_bytes": 1, "scene_reference_anchors": 40,
         "icp_map_voxels": 180, "icp_map_points": 48,
         "channel_records": 577, "entity_log_metric_rows": 9, "trace_rows_in_memory": 320,
         "entity_log_rows_in_memory": 120, "detection_score_samples": 60, "snapshot_bytes": 1,
         "talker_sent_outside": 150, "packet_log_rows_in_memory": 100}


def malloc_trim() -> bool:
    """Hand the C allocator's free memory back to the system (glibc), so that RSS measures what
    is live rather than what malloc keeps from past peaks; False where there is no glibc."""
    import ctypes

    try:
        return bool(ctypes.CDLL("libc.so.6").malloc_trim(0))
    except (OSError, AttributeError):
        return False


def trim_allocators() -> bool:
    """malloc_trim, and the same for Arrow's default memory pool (mimalloc), which the trace's
    and the entity log's Parquet writers use: mimalloc keeps pages it once used resident. In the
    warehouse run (6 robots, semantic) Arrow is first used after the baseline (the entity log's
    first row group at step ~190, the trace's at ~340), and by step 500 mimalloc's arena held
    10 MiB resident against under 1 MiB Arrow had live. A trace writer alone: 8.0 MiB resident
    from its first flush on, the same after each later one (bounded: pages reused, not added);
    after release_unused() 3.3 MiB of it stays, mimalloc's own, left to the tolerance.
    Returns malloc_trim's answer."""
    if "pyarrow" in sys.modules:   # never import it here just to release nothing
        sys.modules["pyarrow"].default_memory_pool().release_unused()
    return malloc_trim()


def rss_mib() -> float:
    """Resident memory of this process now [MiB]."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2 ** 20
    except (OSError, ValueError):
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss   # fallback: the peak
        return peak / 2 ** 20 if sys.platform == "darwin" else peak / 1024


def allocator_mib() -> dict:
    """Where the process's memory sits, by allocator [MiB]:
    - malloc_in_use / malloc_free: glibc's heap (mallinfo2): bytes handed out to native code
      (numpy buffers, KISS-ICP, PyBullet, torch) and bytes it holds free; empty off glibc;
    - pymalloc_blocks / pymalloc_slack: CPython's small-object arenas (sys._debugmallocstats):
      bytes in live objects, and arena bytes holding none (an arena goes back to the system
      only when all of it is free, so objects freed among long-lived ones leave it pinned);
    - arrow_pool_in_use: bytes Arrow's default pool has handed out (the Parquet writers')."""
    out = {}
    import ctypes

    class _Mallinfo2(ctypes.Structure):
        _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                                    "fsmblks", "uordblks", "fordblks", "keepcost")]
    try:
        fn = ctypes.CDLL("libc.so.6").mallinfo2
        fn.restype = _Mallinfo2
        m = fn()
        out["malloc_in_use_mib"] = (m.uordblks + m.hblkhd) / 2 ** 20
        out["malloc_free_mib"] = m.fordblks / 2 ** 20
    except (OSError, AttributeError):
        pass
    if "pyarrow" in sys.modules:
        out["arrow_pool_in_use_mib"] = sys.modules["pyarrow"].default_memory_pool().bytes_allocated() / 2 ** 20
    stats = _pymalloc_stats()
    if stats:
        blocks = stats.get("bytes in allocated blocks", 0)
        arena_bytes = sum(v for k, v in stats.items() if k.startswith("bytes in") or k.startswith("bytes lost to")
                          and "arena map" not in k)
        out["pymalloc_blocks_mib"] = blocks / 2 ** 20
        out["pymalloc_slack_mib"] = (arena_bytes - blocks) / 2 ** 20
    return out


def _pymalloc_stats() -> dict:
    """The '# name = value' lines of sys._debugmallocstats(), which writes to the C stderr."""
    import re
    import tempfile

    if not hasattr(sys, "_debugmallocstats"):
        return {}
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+") as f:
        os.dup2(f.fileno(), 2)
        try:
            sys._debugmallocstats()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        f.seek(0)
        text = f.read()
    out = {}
    for name, value in re.findall(r"^# ([^=]+?)\s*=\s*([\d,]+)$", text, flags=re.M):
        out[re.sub(r"in \d+ unused pools", "in unused pools", name)] = int(value.replace(",", ""))
    return out


def rss_anon_mib() -> float | None:
    """The anonymous part of resident memory [MiB] (/proc/self/status RssAnon): what the
    process allocated. The rest of RSS is file-backed, the pages of the shared libraries'
    code and data (torch alone maps hundreds of MiB), which come in the first time a code
    path runs and are bounded by the libraries' size. None where there is no such line."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("RssAnon:"):
                    return int(line.split()[1]) / 1024
    except (OSError, ValueError):
        pass
    return None


# ---------------------------------------------------------------- what could grow

def _per_robot(ep, fn) -> list[int]:
    return [int(fn(i)) for i in range(len(ep.agents))]


def _scene_sizes(ep) -> dict:
    scenes = [a.know.scene for a in ep.agents]
    if not any(s is not None for s in scenes):
        return {}
    n = lambda i, f: f(scenes[i]) if scenes[i] is not None else 0   # noqa: E731
    return {"scene_anchors": _per_robot(ep, lambda i: n(i, lambda s: len(s._all))),
            "scene_anchor_bytes": _per_robot(ep, lambda i: n(i, lambda s: _voxel_bytes(s._all) + _voxel_bytes(s._own))),
            "scene_own_anchors": _per_robot(ep, lambda i: n(i, lambda s: len(s._own))),
            "scene_reference_anchors": _per_robot(
                ep, lambda i: n(i, lambda s: len(s.relocalizer.refs) if s.relocalizer else 0)),
            "scene_edge_cells": _per_robot(ep, lambda i: n(i, lambda s: int(s._edges.mask.sum())))}


def _voxel_bytes(m) -> int:
    return sum(a.nbytes for a in (m.keys, m.wsum, m.psum, m.cmax, m.vsum))


def _talker_sizes(ep) -> dict:
    talkers = [t for t in getattr(ep, "talkers", []) if hasattr(t, "sent_cells")]
    if not talkers:
        return {}
    return {"talker_sent_cells": [len(t.sent_cells) for t in talkers],
            "talker_sent_voxels": [len(t.sent_voxels) for t in talkers],
            "talker_sent_outside": [len(t.sent_cells.outside) + len(t.sent_voxels.outside) for t in talkers],
            "talker_pending": [len(t.pending_cells) + len(t.pending_anchors) for t in talkers],
            "talker_in_flight": [len(t.in_flight) for t in talkers]}


def _radio_sizes(ep) -> dict:
    if ep.radio is None:
        return {}
    s, ch = ep.radio.scheduler, ep.radio.channel
    out = {"scheduler_queued": int(s.queued()), "scheduler_dropped": len(s.dropped),
           "channel_pending": int(ch.pending()), "channel_records": len(ch.records),
           "packet_log_rows_in_memory": int(ep.radio.log.rows.buffered)}
    out["reassembly_pending"] = sum(len(ib.fragments._pending) for ib in ep.radio.inboxes)
    return out


def _icp_map(sense) -> tuple[int, int]:
    """Points and voxels of one robot's KISS-ICP local map."""
    import numpy as np

    front = getattr(getattr(sense, "loc", None), "icp", None)
    if front is None:
        return 0, 0
    pts = np.asarray(front.icp.local_map.point_cloud())
    if len(pts) == 0:
        return 0, 0
    keys = np.floor(pts / front.cfg.icp_voxel_m).astype(np.int64)
    return len(pts), len(np.unique(keys, axis=0))


def _snapshot_bytes(items) -> int:
    return sum(s.edge_bits.nbytes + s.anchors_xy.nbytes + 64 * len(s.objects) for s in items)


def structure_sizes(ep) -> dict:
    """Element counts of everything in an episode that could grow with its length. Lists
    are per robot. Private attributes are read on purpose: this is a probe, not an API."""
    out = {"trace_rows": int(ep.trace.rows), "trace_rows_in_memory": int(ep.trace.buffered),
           "entity_log_rows_in_memory": ep.entity_log.rows_in_memory,
           "entity_log_metric_rows": sum(len(c["step"]) for c in ep.entity_log._written),
           "objects": _per_robot(ep, lambda i: len(ep.agents[i].know.objects.entities)),
           "blacklist": _per_robot(ep, lambda i: len(ep.agents[i].blacklist)),
           **_scene_sizes(ep), **_talker_sizes(ep), **_radio_sizes(ep)}
    if any(hasattr(s, "loc") for s in ep.sensing):
        maps = [_icp_map(s) for s in ep.sensing]
        out["icp_map_points"] = [n for n, _ in maps]
        out["icp_map_voxels"] = [v for _, v in maps]
    if ep.prof.enabled:
        out["profiler_samples_max"] = max((len(st.kept) for st in ep.prof.stages.values()), default=0)
    out["detection_score_samples"] = len(ep.det_score.errors) + len(ep.det_score.misses)
    out["snapshots"] = len(ep.snapshots.items)
    out["snapshot_bytes"] = _snapshot_bytes(ep.snapshots.items)
    return out


GROUPS = {   # structure -> group, for the verdict
    # bounded: anchors by their voxel caps, ICP maps by KISS-ICP's range around the robot,
    # edge layers and talkers' sent cells are fixed grids over the world, objects by the world
    "scene": ("scene_anchors", "scene_own_anchors", "scene_anchor_bytes", "scene_reference_anchors", "scene_edge_cells",
              "talker_sent_cells", "talker_sent_voxels",
              "talker_sent_outside", "icp_map_points", "icp_map_voxels", "objects"),
    "queues": ("scheduler_queued", "scheduler_dropped", "channel_pending", "reassembly_pending",
               "talker_pending", "talker_in_flight", "channel_records"),
    # linear by design, a few bytes a row: what the run writes (rows held until the next row
    # group) or scores over at the end (trace-check columns, snapshots drawn after)
    "output": ("trace_rows", "trace_rows_in_memory", "entity_log_rows_in_memory", "entity_log_metric_rows",
               "packet_log_rows_in_memory", "detection_score_samples", "snapshots", "snapshot_bytes"),
}


def total(v) -> int:
    return int(sum(v)) if isinstance(v, list) else int(v)


def accounted_mib(sizes: dict, per_element: dict | None = None) -> dict:
    """Estimated memory of the growing structures, per group [MiB] (BYTES per element, or
    per_element where given)."""
    size_of = {**BYTES, **(per_element or {})}
    return {g: sum(size_of.get(k, 0) * total(sizes.get(k, 0)) for k in keys) / 2 ** 20
            for g, keys in GROUPS.items()}


def measure_icp_bytes_per_point(ep) -> float | None:
    """At the end of a run: free every robot's KISS-ICP map and see how much RSS goes (after
    malloc_trim), per map point. None without ICP, or where malloc_trim is missing."""
    import gc

    locs = [s.loc for s in ep.sensing if getattr(getattr(s, "loc", None), "icp", None) is not None]
    points = sum(len(loc.icp.icp.local_map.point_cloud()) for loc in locs)
    if not points or not trim_allocators():
        return None
    before = rss_mib()
    for loc in locs:
        loc.icp = None
    gc.collect()
    trim_allocators()
    return (before - rss_mib()) * 2 ** 20 / points


# ---------------------------------------------------------------- the run

class _Sampler:
    """The episode's progress callback: samples memory every `every` steps and at `last`."""

    def __init__(self, every: int, last: int, baseline: int, heap: bool, trim: bool):
        self.every, self.last, self.baseline, self.heap, self.trim = every, last, baseline, heap, trim
        self.ep = None
        self.samples: list[dict] = []
        self.snap_base = self.snap_end = None
        self.t0 = time.perf_counter()

    def __call__(self, step: int, delivered: int, targets: int) -> None:
        if step % self.every and step != self.last and step != self.baseline:
            return
        import tracemalloc

        row = {"step": step, "rss_mib": rss_mib(), "wall_s": time.perf_counter() - self.t0,
               "delivered": delivered, "sizes": structure_sizes(self.ep)}
        if self.trim:
            trim_allocators()
            row["rss_trimmed_mib"] = rss_mib()
            anon = rss_anon_mib()
            if anon is not None:
                row["rss_trimmed_anon_mib"] = anon
        row["allocators"] = allocator_mib()
        if self.heap:
            row["heap_mib"] = tracemalloc.get_traced_memory()[0] / 2 ** 20
            if step == self.baseline:
                self.snap_base = tracemalloc.take_snapshot()
            if step == self.last:
                self.snap_end = tracemalloc.take_snapshot()
        self.samples.append(row)


def _top_growth(base, end) -> list[dict]:
    """The allocation sites that grew most between two tracemalloc snapshots."""
    import tracemalloc

    skip = [tracemalloc.Filter(False, tracemalloc.__file__), tracemalloc.Filter(False, "<frozen importlib._bootstrap>"),
            tracemalloc.Filter(False, "<unknown>")]
    diff = end.filter_traces(skip).compare_to(base.filter_traces(skip), "lineno")
    out = []
    for d in sorted(diff, key=lambda d: -d.size_diff)[:TOP_SITES]:
        fr = d.traceback[0]
        out.append({"site": f"{_short(fr.filename)}:{fr.lineno}", "growth_mib": d.size_diff / 2 ** 20,
                    "blocks_growth": d.count_diff})
    return out


def _short(path: str) -> str:
    for mark in ("/testbed/", "/site-packages/"):
        if mark in path:
            return path.split(mark, 1)[1]
    return path


def _growth(samples: list[dict], key: str, base: dict, prefix: str) -> dict:
    """Growth of samples[key] from the baseline sample to the end, and its slope over the
    second half of the run (per 100 steps)."""
    end = samples[-1]
    half = [s for s in samples if s["step"] >= end["step"] / 2]
    span = half[-1]["step"] - half[0]["step"]
    slope = (half[-1][key] - half[0][key]) / span * 100 if span > 0 else 0.0
    return {f"{prefix}growth_after_baseline_mib": end[key] - base[key],
            f"{prefix}late_slope_mib_per_100_steps": slope}


def run_memory_bench(world: str = "warehouse", robots: int = 6, mode: str = "semantic", steps: int = 1000,
                     every: int = 50, seed: int = 0, overrides=(), heap: bool = False,
                     baseline: int = BASELINE_STEP, trim: bool = True) -> dict:
    import tempfile
    import tracemalloc
    from pathlib import Path

    from testbed.runner import write_logs
    from testbed.sim.quiet import quiet_stdout

    if not 0 < baseline < steps:
        raise ValueError(f"the baseline step ({baseline}) must lie inside the run (1 to {steps - 1} steps)")
    with quiet_stdout():
        from testbed.episode import Episode
    cfg = config.load(world, overrides=["run.stop_when_done=false", *overrides], mode=mode, robots=robots,
                      seed=seed, max_steps=steps)
    sampler = _Sampler(every, steps, baseline, heap, trim)
    with tempfile.TemporaryDirectory(prefix="testbed-memory-") as scratch:
        rss0 = rss_mib()
        with quiet_stdout():
            ep = Episode(cfg, progress=sampler, stream_dir=scratch)
        sampler.ep = ep
        if heap:
            tracemalloc.start()
        try:
            result = ep.run()
        finally:
            if heap:
                tracemalloc.stop()
        file_bytes = {name: (Path(scratch) / name).stat().st_size for name in write_logs(result, Path(scratch))}
    icp_bytes = measure_icp_bytes_per_point(ep) if trim else None
    per_element = {"icp_map_points": icp_bytes, "icp_map_voxels": 0} if icp_bytes else None
    samples = sampler.samples
    base = next(s for s in samples if s["step"] == baseline)
    end = samples[-1]
    judged = "rss_trimmed_mib" if trim else "rss_mib"
    if trim and all("rss_trimmed_anon_mib" in x for x in samples):
        judged = "rss_trimmed_anon_mib"   # library pages coming in are not the episode's memory
    at_base, at_end = accounted_mib(base["sizes"], per_element), accounted_mib(end["sizes"], per_element)
    accounted = {g: at_end[g] - at_base[g] for g in GROUPS}
    # Python's arenas pinned by a few live objects are allocator slack like glibc's, but
    # measured: counted as accounted, not left to the tolerance.
    accounted["pymalloc_slack"] = _alloc_growth(base, end).get("pymalloc_slack_mib", 0.0)
    unaccounted = end[judged] - base[judged] - sum(accounted.values())
    mid = next(s for s in samples if s["step"] >= end["step"] / 2)   # the second half, past the warm-up
    at_mid = accounted_mib(mid["sizes"], per_element)
    unaccounted_late = (end[judged] - mid[judged] - sum(at_end[g] - at_mid[g] for g in GROUPS)
                        - _alloc_growth(mid, end).get("pymalloc_slack_mib", 0.0))
    out = {
        "scenario": {"world": world, "robots": robots, "mode": mode, "perception": cfg.perception.mode,
                     "steps": steps, "every": every, "seed": seed, "overrides": list(overrides), "heap": heap,
                     "trim": trim},
        "rss_start_mib": rss0,
        "samples": samples,
        "baseline_step": base["step"],
        **_growth(samples, "rss_mib", base, ""),
        **(_growth(samples, "rss_trimmed_mib", base, "live_") if trim else {}),
        **(_growth(samples, judged, base, "anon_") if judged == "rss_trimmed_anon_mib" else {}),
        "judged_on": judged,
        "accounted_growth_mib": accounted,
        "allocator_growth_mib": _alloc_growth(base, end),
        "icp_bytes_per_point_measured": icp_bytes,
        "unaccounted_growth_mib": unaccounted,
        "second_half_from_step": mid["step"],
        "unaccounted_second_half_mib": unaccounted_late,
        "tolerance_mib": TOLERANCE_MIB,
        "bounded": unaccounted <= TOLERANCE_MIB,
        "sizes_at_baseline": base["sizes"],
        "sizes_at_end": end["sizes"],
        "file_bytes": file_bytes,
        "metrics": {k: result.metrics[k] for k in ("steps", "targets_delivered", "targets_total", "wall_s")},
    }
    if heap and sampler.snap_base is not None and sampler.snap_end is not None:
        out["heap_growth_mib"] = end["heap_mib"] - base["heap_mib"]
        out["top_growth"] = _top_growth(sampler.snap_base, sampler.snap_end)
    return out


def _alloc_growth(a: dict, b: dict) -> dict:
    """Growth of each allocator figure from sample a to sample b [MiB]."""
    x, y = a.get("allocators", {}), b.get("allocators", {})
    return {k: y[k] - x[k] for k in y if k in x}


# ---------------------------------------------------------------- printing

def format_memory_bench(r: dict) -> str:
    s = r["scenario"]
    heap, trim = s["heap"], s.get("trim", False)
    b = r["samples"][[x["step"] for x in r["samples"]].index(r["baseline_step"])]
    since = f"since {r['baseline_step']}"
    lines = [f"memory over {s['steps']} steps: {s['world']}, {s['robots']} robots, {s['mode']}, "
             f"{s['perception']} perception, seed {s['seed']}" + (f", {' '.join(s['overrides'])}" if s["overrides"] else ""),
             f"{'step':>6}{'RSS MiB':>10}{since:>11}" + (f"{'trimmed':>10}{since:>11}" if trim else "")
             + (f"{'heap MiB':>10}" if heap else "") + f"{'wall s':>9}{'delivered':>11}"]

    def grown(x, key):
        return f"{x[key] - b[key]:+.1f}" if x["step"] >= b["step"] else ""

    for x in r["samples"]:
        lines.append(f"{x['step']:>6}{x['rss_mib']:>10.1f}{grown(x, 'rss_mib'):>11}"
                     + (f"{x['rss_trimmed_mib']:>10.1f}{grown(x, 'rss_trimmed_mib'):>11}" if trim else "")
                     + (f"{x['heap_mib']:>10.1f}" if heap else "") + f"{x['wall_s']:>9.0f}{x['delivered']:>11}")
    lines.append(f"{'structure':<26}{'group':<8}{'at ' + str(r['baseline_step']):>12}{'at end':>12}")
    group_of = {k: g for g, keys in GROUPS.items() for k in keys}
    for k, v in r["sizes_at_end"].items():
        v0 = r["sizes_at_baseline"].get(k, 0)
        lines.append(f"{k:<26}{group_of.get(k, 'other'):<8}{total(v0):>12}{total(v):>12}")
    if "top_growth" in r:
        lines.append(f"heap growth after step {r['baseline_step']}: {r['heap_growth_mib']:+.1f} MiB (RSS includes "
                     f"tracemalloc's own bookkeeping); top sites:")
        lines += [f"  {t['growth_mib']:+8.2f} MiB {t['blocks_growth']:+8d} blocks  {t['site']}" for t in r["top_growth"]]
    lines.append("streamed to disk, not held: " + ", ".join(f"{k} {v / 2 ** 20:.2f} MiB" for k, v in r["file_bytes"].items()))
    live = (f"; after malloc_trim {r['live_growth_after_baseline_mib']:+.1f} MiB, second-half slope "
            f"{r['live_late_slope_mib_per_100_steps']:+.2f} MiB per 100 steps" if trim else "")
    if r["judged_on"] == "rss_trimmed_anon_mib":
        live += (f"; of it anonymous (allocated, not library pages) {r['anon_growth_after_baseline_mib']:+.1f} MiB, "
                 f"slope {r['anon_late_slope_mib_per_100_steps']:+.2f}")
    acc = r["accounted_growth_mib"]
    if r.get("icp_bytes_per_point_measured"):
        lines.append(f"KISS-ICP maps, measured by freeing them at the end: {r['icp_bytes_per_point_measured']:.0f} B a point")
    if r.get("allocator_growth_mib"):
        lines.append(f"by allocator after step {r['baseline_step']}: " + ", ".join(
            f"{k.removesuffix('_mib').replace('_', ' ')} {v:+.1f} MiB" for k, v in r["allocator_growth_mib"].items()))
    lines.append(f"verdict: RSS grew {r['growth_after_baseline_mib']:+.1f} MiB after step {r['baseline_step']} "
                 f"(second-half slope {r['late_slope_mib_per_100_steps']:+.2f} MiB per 100 steps){live}. "
                 f"Accounted: bounded scene {acc['scene']:+.1f} MiB, output {acc['output']:+.1f} MiB, queues "
                 f"{acc['queues']:+.1f} MiB, Python arena slack {acc.get('pymalloc_slack', 0.0):+.1f} MiB; the rest {r['unaccounted_growth_mib']:+.1f} MiB"
                 + {"rss_trimmed_anon_mib": " (anonymous, after malloc_trim)", "rss_trimmed_mib": " (after malloc_trim)"}
                 .get(r["judged_on"], "") + f" against {r['tolerance_mib']:.0f} MiB allowed: "
                 + ("bounded" if r["bounded"] else "NOT bounded")
                 + f"; from step {r['second_half_from_step']} on, the rest is {r['unaccounted_second_half_mib']:+.1f} MiB")
    return "\n".join(lines)
