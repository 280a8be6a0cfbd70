"""Refactoring and speed work must not change results: fixed seeds give these exact metrics.
Regenerate a file only for an intended change of behaviour, and say so in the commit:
`python tests/test_golden.py` rewrites them all."""
import json
import sys
from pathlib import Path

import pytest

from conftest import what_it_computed
from testbed import config
from testbed.runner import run_to_dir

GOLDEN = Path(__file__).parent / "golden"

# file name -> (world, mode, perception, robots, seed, steps); steps None: the world's own limit
CASES = {
    "small_oracle_ideal_seed0.json": ("small", "oracle", "ideal", None, 0, None),
    "warehouse_semantic_realistic_r4_s0_80.json": ("warehouse", "semantic", "realistic", 4, 0, 80),
    "warehouse_raw_ideal_r6_s0_80.json": ("warehouse", "raw", "ideal", 6, 0, 80),
}
SLOW = {"warehouse_semantic_realistic_r4_s0_80.json", "warehouse_raw_ideal_r6_s0_80.json"}


def episode_metrics(case: str, out: Path) -> dict:
    world, mode, perception, robots, seed, steps = CASES[case]
    cfg = config.load(world, overrides=[f"perception.mode={perception}"], mode=mode, robots=robots,
                      seed=seed, max_steps=steps)
    m = run_to_dir(cfg, out, plot=False)
    assert {"testbed_version", "git_commit", "git_dirty", "date_utc", "python", "packages", "cpu"} <= set(m["provenance"])
    return json.loads(json.dumps(what_it_computed(m), sort_keys=True))   # tuples as lists, as the file has them


@pytest.mark.parametrize("case", [pytest.param(c, marks=[pytest.mark.slow] if c in SLOW else [])
                                  for c in CASES])
def test_metrics_match_golden(case, tmp_path):
    assert episode_metrics(case, tmp_path / "run") == json.loads((GOLDEN / case).read_text())


if __name__ == "__main__":
    import tempfile

    for name in sys.argv[1:] or CASES:
        with tempfile.TemporaryDirectory() as tmp:
            (GOLDEN / name).write_text(json.dumps(episode_metrics(name, Path(tmp)), sort_keys=True) + "\n")
        print("wrote", name)
