"""Speed work must not change results: a fixed seed on `small` gives these exact metrics.
Regenerate the file only for an intended change of behaviour, and say so in the commit."""
import json
from pathlib import Path

from testbed import config
from testbed.runner import run_to_dir

GOLDEN = Path(__file__).parent / "golden" / "small_oracle_ideal_seed0.json"


def test_small_metrics_match_golden(tmp_path):
    cfg = config.load("small", overrides=["perception.mode=ideal"], mode="oracle", seed=0)
    m = run_to_dir(cfg, tmp_path / "run", plot=False)
    m.pop("wall_s")
    assert {"testbed_version", "git_commit", "git_dirty", "date_utc", "python", "packages", "cpu"} <= set(m["provenance"])
    m.pop("provenance")   # where and when it ran, not what it computed
    assert json.loads(json.dumps(m, sort_keys=True)) == json.loads(GOLDEN.read_text())
