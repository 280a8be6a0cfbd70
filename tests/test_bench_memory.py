"""`testbed bench memory` and what keeps a long episode's memory bounded: the structure of the
figures (no memory thresholds: this machine is shared), streamed logs identical to in-memory
ones, bounded profiler, drop log and packet records, the sent-key grids, run.stop_when_done."""
import json
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings, strategies as st

from testbed.comms.keygrid import KeyGrid
from testbed.comms.scheduler import DROP_LOG, Scheduler
from testbed.profiling import Profiler
from testbed.trace import Trace


def run(*args):
    return subprocess.run([sys.executable, "-m", "testbed", *args], capture_output=True, text=True, timeout=900)


def test_bench_memory_table_and_json(tmp_path):
    out = tmp_path / "mem" / "memory.json"
    r = run("bench", "memory", "small", "--robots", "2", "--steps", "30", "--every", "10", "--baseline", "10",
            "--set", "perception.mode=ideal", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "RSS MiB" in r.stdout and "since 10" in r.stdout and r.stdout.splitlines()[-1].startswith("verdict:")
    res = json.loads(out.read_text())
    assert res["scenario"]["steps"] == 30 and res["scenario"]["perception"] == "ideal"
    assert [s["step"] for s in res["samples"]] == [10, 20, 30]
    assert res["metrics"]["steps"] == 30 and res["baseline_step"] == 10
    assert all(s["rss_mib"] > 0 and s["rss_trimmed_mib"] > 0 for s in res["samples"])
    assert res["scenario"]["trim"] and res["judged_on"] == "rss_trimmed_anon_mib" and "live_growth_after_baseline_mib" in res
    assert all(0 < s["rss_trimmed_anon_mib"] < s["rss_trimmed_mib"] for s in res["samples"])
    assert isinstance(res["bounded"], bool)
    assert set(res["accounted_growth_mib"]) == {"scene", "output", "queues", "pymalloc_slack"}
    alloc = res["samples"][-1]["allocators"]
    assert alloc["pymalloc_blocks_mib"] > 1 and alloc["pymalloc_slack_mib"] >= 0 and alloc["malloc_in_use_mib"] > 1
    assert res["accounted_growth_mib"]["pymalloc_slack"] == pytest.approx(res["allocator_growth_mib"]["pymalloc_slack_mib"])
    assert "by allocator after step 10" in r.stdout and "Python arena slack" in r.stdout
    assert res["unaccounted_growth_mib"] == pytest.approx(
        res["anon_growth_after_baseline_mib"] - sum(res["accounted_growth_mib"].values()))
    end, base = res["sizes_at_end"], res["sizes_at_baseline"]
    assert end["trace_rows"] == 2 * 30 and base["trace_rows"] == 2 * 10
    assert len(end["scene_anchors"]) == 2 and len(end["objects"]) == 2      # per robot
    for key in ("scheduler_dropped", "channel_records", "talker_sent_cells", "talker_sent_outside",
                "entity_log_rows_in_memory", "packet_log_rows_in_memory", "snapshot_bytes"):
        assert key in end
    assert res["icp_bytes_per_point_measured"] is None            # ideal perception: no KISS-ICP
    assert res["second_half_from_step"] == 20 and "unaccounted_second_half_mib" in res
    assert res["file_bytes"]["trace.parquet"] > 0 and res["file_bytes"]["entities.parquet"] > 0
    assert res["file_bytes"]["packets.parquet"] > 0


def test_bench_memory_rejects_a_late_baseline():
    r = run("bench", "memory", "small", "--steps", "50", "--baseline", "50")
    assert r.returncode == 2 and "--baseline" in r.stderr and "Traceback" not in r.stderr


def test_stop_when_done_off_runs_every_step(small_cfg):
    from testbed.episode import Episode

    done = Episode(small_cfg(mode="oracle")).run().metrics
    assert done["completed"] and done["steps"] < 150
    m = Episode(small_cfg(mode="oracle", **{"run.stop_when_done": "false",
                                            "run.max_steps": done["steps"] + 3})).run().metrics
    assert m["completed"] and m["steps"] == done["steps"] + 3
    assert m["delivery_step"] == done["delivery_step"]


# ---------------------------------------------------------------- streamed logs

def _fill(trace: Trace, steps: int, robots: int = 3) -> None:
    for step in range(1, steps + 1):
        for r in range(robots):
            trace.add(step=step, robot=r, x=0.5 * step + r, state="fetch" if (step + r) % 2 else "explore",
                      target_truth=step % 2, events="" if step % 3 else "claim:1")
        trace.end_step()


def _pursuits(cols) -> int:
    from testbed.scoring.quality import duplicate_pursuits

    return duplicate_pursuits(cols)


def test_streamed_trace_is_the_in_memory_trace(tmp_path):
    mem, streamed = Trace(per_step={"p": _pursuits}), Trace(tmp_path / "t.parquet", flush_rows=7, per_step={"p": _pursuits})
    _fill(mem, 20)
    _fill(streamed, 20)
    assert streamed.buffered < 7 + 3 and mem.buffered == 60 and streamed.rows == mem.rows == 60
    assert (tmp_path / "t.parquet.part").exists() and not (tmp_path / "t.parquet").exists()   # unfinished
    assert streamed.totals() == mem.totals() and mem.totals()["p"] > 0
    mem.write(tmp_path / "m.parquet")
    streamed.write(tmp_path / "t.parquet")
    assert pq.read_table(tmp_path / "t.parquet").equals(pq.read_table(tmp_path / "m.parquet"))
    assert pq.ParquetFile(tmp_path / "t.parquet").num_row_groups > 1
    assert not list(tmp_path.glob("*.part"))
    with pytest.raises(ValueError):
        streamed.write(tmp_path / "elsewhere.parquet")


def test_streamed_entity_log_is_the_in_memory_log(tmp_path):
    from testbed.scoring.entity_log import EntityLog
    from testbed.scene.objects import ObjectTable

    class A:
        def __init__(self, i, objects):
            self.id, self.know = i, type("K", (), {"objects": objects})()

    logs = [EntityLog(["red", "blue"], 1.0), EntityLog(["red", "blue"], 1.0, tmp_path / "e.parquet", flush_rows=5)]
    tables = [ObjectTable(0, 1.0), ObjectTable(1, 1.0)]
    truth = np.array([[1.0, 1.0, 0.1], [4.0, 4.0, 0.1]])
    for step in range(1, 13):
        if step in (1, 4, 9):
            tables[step % 2].observe("red" if step < 5 else "blue", (1.0 + step / 10, 1.0 + step / 5, 0.1), 0.1, step)
        for log in logs:
            log.record(step, [A(0, tables[0]), A(1, tables[1])], truth, [True, True])
    mem, streamed = logs
    assert streamed.rows_in_memory < 5 + 3
    for k, v in mem.metric_columns().items():
        assert np.array_equal(v, streamed.metric_columns()[k], equal_nan=v.dtype.kind == "f")
    mem.write(tmp_path / "m.parquet")
    streamed.write(tmp_path / "e.parquet")
    assert pq.read_table(tmp_path / "e.parquet").equals(pq.read_table(tmp_path / "m.parquet"))


# ---------------------------------------------------------------- bounded helpers

def test_profiler_keeps_a_bounded_sample_with_exact_totals():
    a, b = Profiler(True, keep=16), Profiler(True, keep=16)
    times = np.random.default_rng(0).uniform(0.001, 0.002, 1000)
    for t in times:
        a.add("render", float(t))
        b.add("render", float(t))
    s = a.summary()["render"]
    assert s["calls"] == 1000 and s["total_s"] == pytest.approx(times.sum())
    assert len(a.stages["render"].kept) == 16 and a.stages["render"].kept == b.stages["render"].kept
    assert 1.0 < s["median_ms"] < 2.0
    few = Profiler(True, keep=16)
    for t in times[:9]:
        few.add("edges", float(t))
    assert few.summary()["edges"]["median_ms"] == pytest.approx(1e3 * np.median(times[:9]))   # exact below keep
    assert Profiler(False).summary() == {}


def test_scheduler_drop_log_is_bounded_and_read_by_cursor():
    s = Scheduler(8 * 100, 1, "fifo", queue_bits=8 * 50)
    s.enqueue(0, bytes(40), "raw", tag="kept")
    for i in range(DROP_LOG + 10):
        s.enqueue(0, bytes(40), "raw", tag=i)   # the queue is full: tail drops
    assert s.drops == DROP_LOG + 10 and len(s.dropped) == DROP_LOG and s.stats["tail-drop"] == DROP_LOG + 10
    assert [t for _, t, _ in s.drops_since(s.drops - 2)] == [DROP_LOG + 8, DROP_LOG + 9]
    assert s.drops_since(s.drops) == []
    with pytest.raises(RuntimeError):
        s.drops_since(0)


keys2 = st.lists(st.tuples(st.integers(-8, 30), st.integers(-8, 30)), max_size=60)


@settings(max_examples=80, deadline=None)
@given(st.lists(keys2, min_size=1, max_size=5), keys2)
def test_keygrid_is_a_set(batches, probe):
    grid, ref = KeyGrid((0, 0), (20, 10)), set()       # keys outside the box go to the fallback set
    for b in batches:
        assert grid.missing(np.array(b, dtype=np.int64).reshape(-1, 2)) == set(b) - ref
        grid.add(b)
        ref |= set(b)
    assert len(grid) == len(ref)
    assert list(grid.contains(probe)) == [k in ref for k in probe]
    assert grid.missing(set(probe)) == set(probe) - ref


def test_keygrid_covering_box():
    g = KeyGrid.covering((-2.0, -2.0, -2.0), (32.0, 22.0, 4.5), 0.25)
    assert g.grid.shape == (137, 97, 27) and g.grid.nbytes < 400_000
    g.add([(0, 0, 0), (500, 0, 0)])
    assert (0, 0, 0) in g and (500, 0, 0) in g and (1, 0, 0) not in g and g.outside == {(500, 0, 0)}


def test_channel_keeps_the_latest_packet_records():
    from testbed.comms.channel import RECORD_LOG, Channel
    from testbed.comms.settings import ChannelConfig

    ch = Channel(ChannelConfig(), 2, np.random.default_rng(0), 1.0)
    for i in range(RECORD_LOG + 5):
        ch.send(i, 0, bytes([1, 2, 0, 0]))
    assert ch.sent == RECORD_LOG + 5 and len(ch.records) == RECORD_LOG
    assert ch.records[-1].pid == RECORD_LOG + 4 and ch.records[0].pid == 5
    assert len(ch.deliver(RECORD_LOG + 5)) == RECORD_LOG + 5
