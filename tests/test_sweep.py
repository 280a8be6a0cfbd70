"""Sweeps: validation before any run, local processes vs Ray give the same table, resuming after
a kill redoes no finished run, a crashing run is recorded and the sweep goes on."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from testbed.config import ConfigError
from testbed.experiments import sweep as sw
from testbed.experiments.results import read_table

# 2 modes x 2 team sizes x 2 seeds on the small world, short episodes
SPEC = {"name": "tiny", "world": "small",
        "base": {"perception.mode": "ideal", "run.max_steps": 30},
        "grid": {"mode": ["oracle", "none"], "robots": [1, 2]},
        "seeds": 2}
_SHARED = {}


def shared_sweep(tmp_path_factory):
    """One local 2-worker sweep for this module and test_report (memoised per session)."""
    if "out" not in _SHARED:
        out = tmp_path_factory.mktemp("tiny-sweep")
        _SHARED["summary"] = sw.run_sweep(sw.parse_spec(SPEC), out, workers=2, progress=False)
        _SHARED["out"] = out
    return _SHARED["out"], _SHARED["summary"]


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    return shared_sweep(tmp_path_factory)


def metric_table(rows):
    """The table without what legitimately differs between identical runs (wall time, date)."""
    return sorted(({k: v for k, v in r.items() if not k.endswith("wall_s") and k != "provenance.date_utc"}
                   for r in rows),
                  key=lambda r: r["id"])


def test_local_sweep_writes_folders_table_and_meta(local):
    out, summary = local
    assert (summary["runs"], summary["ok"], summary["failed"]) == (8, 8, 0)
    rows = read_table(out / "results.parquet")
    assert len(rows) == 8 and {r["status"] for r in rows} == {"ok"}
    for col in ("id", "mode", "robots", "seed", "perception.mode", "steps", "comm_bits",
                "distance_m", "discovery_step", "provenance.git_commit", "provenance.date_utc"):
        assert col in rows[0], col
    # one column per quantity: run.mode is mode, perception.mode is perception
    assert not [c for c in rows[0] if c in ("run.mode", "run.robots", "run.seed", "perception")]
    assert json.loads(rows[0]["discovery_step"])  # lists kept as JSON
    for r in rows:
        assert (out / "runs" / r["id"] / "metrics.json").is_file()
        params = json.loads((out / "runs" / r["id"] / "params.json").read_text())["params"]
        assert (params["run.mode"], params["run.robots"], params["run.seed"]) == (r["mode"], r["robots"], r["seed"])
    meta = json.loads((out / "meta.json").read_text())
    assert meta["executor"] == "local" and meta["version"] and "git_commit" in meta and meta["date"]
    resolved = yaml.safe_load((out / "sweep.yaml").read_text())
    assert resolved["grid"] == {"run.mode": ["oracle", "none"], "run.robots": [1, 2]}
    assert resolved["seeds"] == [0, 1]


def test_same_seed_same_world_across_modes(local):
    out, _ = local
    rows = read_table(out / "results.parquet")
    by = {(r["mode"], r["robots"], r["seed"]): r for r in rows}
    # the world (targets) depends on the seed only, so both modes see the same number of them
    for n in (1, 2):
        for s in (0, 1):
            assert by[("oracle", n, s)]["targets_total"] == by[("none", n, s)]["targets_total"]


def test_ray_matches_local(local, tmp_path):
    pytest.importorskip("ray")
    out, summary = local
    ray_summary = sw.run_sweep(sw.parse_spec(SPEC), tmp_path, workers=2, executor="ray", progress=False)
    assert ray_summary["ok"] == 8
    assert json.loads((tmp_path / "meta.json").read_text())["executor"] == "ray"
    assert metric_table(read_table(tmp_path / "results.parquet")) == metric_table(read_table(out / "results.parquet"))


def test_rerun_skips_finished(local):
    out, _ = local
    before = {p: p.stat().st_mtime_ns for p in out.glob("runs/*/metrics.json")}
    again = sw.run_sweep(sw.parse_spec(SPEC), out, workers=2, progress=False)
    assert again["skipped"] == 8 and again["ok"] == 8
    assert {p: p.stat().st_mtime_ns for p in out.glob("runs/*/metrics.json")} == before


def test_a_folder_made_by_other_code_is_refused(local, tmp_path):
    import shutil

    src, _ = local
    out = tmp_path / "copy"
    shutil.copytree(src, out)
    meta = json.loads((out / "meta.json").read_text())
    assert meta["code_fingerprint"] == sw.code_fingerprint(sw.parse_spec(SPEC).world_path)
    (out / "meta.json").write_text(json.dumps({**meta, "code_fingerprint": "0" * 16}))
    with pytest.raises(ConfigError, match="other code"):
        sw.run_sweep(sw.parse_spec(SPEC), out, workers=2, progress=False)
    again = sw.run_sweep(sw.parse_spec(SPEC), out, workers=2, progress=False, allow_other_code=True)
    assert again["skipped"] == 8


def test_killed_sweep_resumes_without_redoing(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump({**SPEC, "grid": {"mode": ["oracle", "none"]}}))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "testbed", "sweep", str(spec), "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 120
    while not list(out.glob("runs/*/metrics.json")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the whole group, as a terminal's Ctrl-C would reach it
    proc.wait()
    finished = {p: p.stat().st_mtime_ns for p in out.glob("runs/*/metrics.json")}
    assert 1 <= len(finished) < 4
    summary = sw.run_sweep(sw.load_spec(spec), out, progress=False)
    assert summary["skipped"] == len(finished) and summary["ok"] == 4
    assert all(p.stat().st_mtime_ns == m for p, m in finished.items())
    assert len(read_table(out / "results.parquet")) == 4


@pytest.mark.parametrize("grid, key", [({"noise.scael": [1, 2]}, "noise.scael"),
                                       ({"noise.scale": [1, -1]}, "noise.scale"),
                                       ({"robots": [2, 99]}, "run.robots")])
def test_bad_key_or_value_fails_before_any_run(tmp_path, grid, key):
    with pytest.raises(ConfigError) as e:
        sw.run_sweep(sw.parse_spec({**SPEC, "grid": grid}), tmp_path / "x", progress=False)
    assert key in str(e.value) and "\n" not in str(e.value)
    assert not (tmp_path / "x").exists()


def test_bad_spec_cli_one_line_exit_2(tmp_path):
    spec = tmp_path / "bad.yaml"
    spec.write_text(yaml.safe_dump({**SPEC, "grid": {"mode": ["oracle"], "coordination.alfa": [1]}}))
    r = subprocess.run([sys.executable, "-m", "testbed", "sweep", str(spec), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0, r.stderr
    assert "coordination.alfa" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()


def test_spec_shape_errors():
    for bad, word in [({**SPEC, "grdi": {}}, "grdi"), ({**SPEC, "seeds": 0}, "seeds"),
                      ({**SPEC, "grid": {"mode": []}}, "mode"), ({**SPEC, "grid": {"mode": ["raw", "raw"]}}, "twice"), ({**SPEC, "base": {"run.seed": 3}}, "seeds"),
                      ({**SPEC, "world": None}, "world")]:
        with pytest.raises(ConfigError, match=word):
            sw.parse_spec(bad)


def test_failing_run_is_recorded_and_sweep_goes_on(tmp_path):
    # 500 targets cannot be placed in the small world: the episode raises while building it
    spec = sw.parse_spec({**SPEC, "grid": {"mode": ["none"], "robots": [1], "world.targets.count": [3, 500]},
                          "seeds": 1})
    summary = sw.run_sweep(spec, tmp_path, progress=False)  # serial, in this process
    assert (summary["ok"], summary["failed"]) == (1, 1)
    rows = {r["world.targets.count"]: r for r in read_table(tmp_path / "results.parquet")}
    assert rows[500]["status"] == "failed" and "could not place" in rows[500]["error"]
    assert (tmp_path / "runs" / rows[500]["id"] / "failed.json").is_file()
    assert rows[3]["status"] == "ok" and rows[3]["error"] is None
    again = sw.run_sweep(spec, tmp_path, progress=False)  # a rerun retries only the failed run
    assert again["skipped"] == 1 and again["failed"] == 1


def test_ids_stable_and_distinct():
    a, b = sw.points(sw.parse_spec(SPEC)), sw.points(sw.parse_spec(SPEC))
    assert [p.id for p in a] == [p.id for p in b] and len({p.id for p in a}) == 8
    other = sw.points(sw.parse_spec({**SPEC, "base": {**SPEC["base"], "run.max_steps": 31}}))
    assert not {p.id for p in a} & {p.id for p in other}  # a changed base makes new runs
    assert all(p.params["run.seed"] in (0, 1) for p in a)


def test_presets_are_valid():
    names = sw.preset_names()
    assert {"pose-noise", "team-size", "bandwidth", "loss", "paper"} <= set(names)
    for name in names:
        assert sw.check(sw.preset(name))
    pose = sw.preset("pose-noise")
    assert pose.grid == {"noise.scale": [0, 0.5, 1, 2, 4], "run.mode": ["semantic", "raw"]}
    assert pose.seeds == [0, 1, 2, 3, 4] and pose.world == "warehouse"
    assert len(sw.points(sw.with_seeds(sw.preset("paper"), 1))) == 4
    with pytest.raises(ConfigError, match="unknown preset"):
        sw.preset("nope")


HEAD = ("import sys, ray; ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False); "
        "print(ray.get_runtime_context().gcs_address, flush=True); sys.stdin.read(); ray.shutdown()")


def test_ray_cluster_runs_no_more_than_workers_at_once(tmp_path):
    """A Ray head on this machine stands in for a cluster: with --workers 1 its two CPUs run
    one task at a time (each run's params.json is written at its start, metrics.json at its end)."""
    pytest.importorskip("ray")
    head = subprocess.Popen([sys.executable, "-c", HEAD], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    try:
        address = head.stdout.readline().strip()
        assert address, "the Ray head did not start"
        spec = sw.parse_spec({**SPEC, "base": {**SPEC["base"], "run.max_steps": 5},
                              "grid": {"mode": ["oracle", "none"], "robots": [1]}, "seeds": [0]})
        summary = sw.run_sweep(spec, tmp_path, workers=1, executor="ray", address=address, progress=False)
    finally:
        head.stdin.close()
        head.wait(timeout=60)
    assert summary["ok"] == 2
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert (meta["executor"], meta["workers"], meta["address"]) == ("ray", 1, address)
    spans = sorted(((d / "params.json").stat().st_mtime, (d / "metrics.json").stat().st_mtime)
                   for d in (tmp_path / "runs").iterdir())
    assert all(nxt[0] >= prev[1] for prev, nxt in zip(spans, spans[1:])), spans


def test_unreachable_ray_address_fails_fast_and_writes_nothing(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(SPEC))
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "testbed", "sweep", str(spec), "--address", "127.0.0.1:1",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=60)
    assert time.monotonic() - t0 < 30
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0, r.stderr
    assert "cannot reach the Ray cluster at 127.0.0.1:1" in r.stderr
    assert not (tmp_path / "o").exists()


def test_address_without_ray_executor_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="--executor ray"):
        sw.run_sweep(sw.parse_spec(SPEC), tmp_path / "o", address="127.0.0.1:1", progress=False)
    assert not (tmp_path / "o").exists()


def test_preset_index_agrees_with_the_parsed_presets():
    from testbed.experiments.preset_index import preset_info

    for name in sw.preset_names():
        info, spec = preset_info(name), sw.preset(name)
        assert info.runs == len(sw.points(spec)) and info.world == spec.world
        assert info.description and "\n" not in info.description
    assert preset_info("pose-noise").runs == 50


def test_cpu_estimate_scales_the_measured_run():
    from testbed import config
    from testbed.experiments.plan import MEASURED, run_cpu_s

    m = MEASURED[("warehouse", "realistic")]
    base = config.load("warehouse", overrides=["perception.mode=realistic"], robots=m.robots)
    assert run_cpu_s(base) == pytest.approx(m.cpu_s)
    assert run_cpu_s(config.load("warehouse", robots=2 * m.robots)) == pytest.approx(2 * m.cpu_s)
    assert run_cpu_s(config.load("warehouse", robots=m.robots, max_steps=m.steps // 2)) == pytest.approx(
        m.cpu_s * (m.steps // 2) / m.steps)
    custom = config.load("small", overrides=["world.name=custom"])
    assert run_cpu_s(custom) is None


def test_dry_run_counts_finished_runs_and_writes_nothing(local):
    from testbed.experiments.plan import describe

    out, _ = local
    before = sorted(p.stat().st_mtime_ns for p in out.rglob("*"))
    text = describe(sw.parse_spec(SPEC), out, workers=2, executor="local")
    assert text.startswith("sweep tiny: 8 runs on small (4 grid points x 2 seeds)")
    assert "8 of 8 runs already finished" in text and "run.robots: 1, 2" in text
    assert sorted(p.stat().st_mtime_ns for p in out.rglob("*")) == before
