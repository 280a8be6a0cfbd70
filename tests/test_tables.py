"""Tables a reader understands without the source: every column of an episode's Parquet files
described (unit, meaning), codes as names, events structured, provenance in the schema and in
metrics.json."""
import json

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from testbed import config, provenance, tables
from testbed.runner import run_to_dir


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    cfg = config.load("small", overrides=["perception.mode=ideal", "run.max_steps=8"], mode="semantic")
    run_to_dir(cfg, out, plot=False)
    return out


@pytest.mark.parametrize("name", ["trace", "entities", "packets"])
def test_every_column_is_described_and_the_table_named(run, name):
    path = run / f"{name}.parquet"
    described = tables.describe(path)
    assert described and not [d["name"] for d in described if d["description"] == tables.UNDOCUMENTED]
    meta = pq.read_schema(path).metadata
    assert meta[b"testbed.table"] == name.encode()
    assert json.loads(meta[b"testbed.provenance"])["python"]


def test_units_codes_and_events(run):
    units = {d["name"]: d["unit"] for d in tables.describe(run / "trace.parquet")}
    assert units["x_true"] == "m" and units["yaw_est"] == "rad" and units["t"] == "s"
    trace = pq.read_table(run / "trace.parquet")
    assert trace.schema.field("events").type == tables.EVENT_TYPE
    kinds = {e["kind"] for step in trace.column("events").to_pylist() for e in step}
    assert "discover" in kinds
    entities = pq.read_table(run / "entities.parquet")
    status = entities.schema.field("status")
    assert pa.types.is_dictionary(status.type) and json.loads(status.metadata[b"codes"]) == list(tables.STATUS_NAMES)
    assert set(entities.column("status").to_pylist()) <= set(tables.STATUS_NAMES)


def test_events_parse_every_form():
    cells = tables.parse_events(["", "discover:65536;claim:65536", "fix:+0.13:-0.05;stuck"]).to_pylist()
    assert cells[0] == []
    assert [(e["kind"], e["entity"]) for e in cells[1]] == [("discover", 65536), ("claim", 65536)]
    fix, stuck = cells[2]
    assert fix["kind"] == "fix" and fix["dx_m"] == pytest.approx(0.13) and fix["dy_m"] == pytest.approx(-0.05)
    assert fix["entity"] is None and stuck == {"kind": "stuck", "entity": None, "dx_m": None, "dy_m": None}


def test_metrics_json_records_provenance(run):
    p = json.loads((run / "metrics.json").read_text())["provenance"]
    assert p["testbed_version"] and p["date_utc"].endswith("+00:00") and p["python"]
    assert set(p["packages"]) >= {"pybullet", "numpy", "torch", "open3d", "kiss-icp", "filterpy"}
    assert p["git_commit"] is None or len(p["git_commit"]) == 40
    assert p["git_dirty"] in (None, True, False) and "cpu" in p


def test_provenance_without_git_is_null(monkeypatch):
    def no_git(*a, **k):
        raise FileNotFoundError("git")

    provenance._static.cache_clear()
    monkeypatch.setattr(provenance.subprocess, "run", no_git)
    try:
        p = provenance.provenance()
        assert p["git_commit"] is None and p["git_dirty"] is None and p["testbed_version"]
    finally:
        provenance._static.cache_clear()


def test_a_config_key_is_described_by_its_field():
    col = tables.result_column("run.snapshot_every")
    assert "scene_<step>.png" in col.meaning
    assert tables.result_column("comm_latency_steps.semantic").unit == "step"
    assert tables.result_column("provenance.packages.numpy").meaning.startswith("version")
    assert tables.result_column("no_such_metric").meaning == tables.UNDOCUMENTED


def test_the_trace_checks_rerun_on_the_file_give_the_runs_metrics(run):
    import math

    from testbed.scoring.trace_checks import trace_metrics

    cols = pq.read_table(run / "entities.parquet").to_pydict()
    cols["status"] = tables.codes(cols["status"], tables.ENTITIES["status"])
    cols["error"] = [math.nan if e is None else e for e in cols["error"]]
    again = trace_metrics(cols)
    m = json.loads((run / "metrics.json").read_text())
    assert again["status_regressions"] == m["status_regressions"]
    assert again["max_duplicate_lifetime_steps"] == m["max_duplicate_lifetime_steps"]
    assert again["object_error_mission_m"] == pytest.approx(m["object_error_mission_m"], rel=1e-6, nan_ok=True)
