"""scripts/team_error_ceiling.py: the best a team could do by averaging its frames."""
import importlib.util
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "team_error_ceiling.py"


def load():
    spec = importlib.util.spec_from_file_location("team_error_ceiling", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_opposite_errors_average_out_and_shared_ones_do_not(tmp_path):
    mod = load()
    # step 0: robots 0 and 1 are 0.3 m off in opposite directions; step 1: both 0.4 m off alike
    rows = {"step": [0, 0, 1, 1], "x_true": [0.0] * 4, "y_true": [0.0] * 4,
            "x_est": [0.3, -0.3, 0.4, 0.4], "y_est": [0.0] * 4, "sd_x_est": [0.1] * 4, "sd_y_est": [0.1] * 4}
    f = tmp_path / "runs" / "a" / "trace.parquet"
    f.parent.mkdir(parents=True)
    pq.write_table(pa.table(rows), f)
    own, mean, weighted = mod.run_ceiling(f)
    assert own == pytest.approx(((0.09 * 2 + 0.16 * 2) / 4) ** 0.5)
    assert mean == pytest.approx((0.16 / 2) ** 0.5) and weighted == pytest.approx(mean)
    assert mod.main([str(tmp_path)]) == 0
    assert mod.main([str(tmp_path / "none")]) == 1
