"""`testbed edges compare`: grey-level agreement of two folders of edge maps, by file stem."""
import subprocess
import sys

import numpy as np
from click.testing import CliRunner
from PIL import Image

from testbed.cli.main import cli
from testbed.edge_training.compare import compare_edge_maps


def _save(folder, name, arr):
    folder.mkdir(exist_ok=True)
    Image.fromarray(arr.astype(np.uint8)).save(folder / name)


def _compare(*args):
    return CliRunner().invoke(cli, ["edges", "compare", *map(str, args)])


def test_differences_are_measured_and_judged_by_tolerance(tmp_path):
    a = np.zeros((10, 20)); a[3, :] = 200
    b = a.copy(); b[3, :4] = 201; b[7, 7] = 3
    _save(tmp_path / "ours", "x.png", a); _save(tmp_path / "ours", "extra.png", a)
    _save(tmp_path / "ref", "x.png", b)
    (row,) = compare_edge_maps(tmp_path / "ours", tmp_path / "ref")   # extra maps of ours ignored
    assert row.name == "x" and row.max_diff == 3 and abs(row.differing - 5 / 200) < 1e-12
    assert abs(row.mean_diff - 7 / 200) < 1e-12 and row.agrees(3) and not row.agrees(2)
    r = _compare(tmp_path / "ours", tmp_path / "ref", "--tolerance", "3")
    assert r.exit_code == 0 and "1 of 1 edge maps agree within 3" in r.output
    r = _compare(tmp_path / "ours", tmp_path / "ref")
    assert r.exit_code == 1 and "DIFFERS" in r.output


def test_unmatched_or_mismatched_maps_are_one_clear_error(tmp_path):
    _save(tmp_path / "ours", "x.png", np.zeros((10, 20)))
    _save(tmp_path / "ref", "y.png", np.zeros((10, 20)))
    r = _compare(tmp_path / "ours", tmp_path / "ref")
    assert r.exit_code == 1 and "no counterpart" in r.output and "y" in r.output
    _save(tmp_path / "ref2", "x.png", np.zeros((11, 20)))
    r = _compare(tmp_path / "ours", tmp_path / "ref2")
    assert r.exit_code == 1 and "ours is 20x10, the reference 20x11" in r.output
    r = _compare(tmp_path / "ours", tmp_path / "nothing")
    assert r.exit_code == 1 and "is not a folder" in r.output
    (tmp_path / "empty").mkdir()
    r = _compare(tmp_path / "ours", tmp_path / "empty")
    assert r.exit_code == 1 and "holds no edge maps" in r.output


def test_cli_error_has_no_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "testbed", "edges", "compare", str(tmp_path / "a"), str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "Traceback" not in r.stderr and "is not a folder" in r.stderr
