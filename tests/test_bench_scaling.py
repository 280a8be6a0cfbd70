"""`testbed bench --robots 1,2`: one episode per team size, a scaling table and its JSON
(no timing assertions: this machine is shared); a bad team size is one line, exit 2."""
import json
import subprocess
import sys


def run(*args):
    return subprocess.run([sys.executable, "-m", "testbed", *args], capture_output=True, text=True, timeout=600)


def test_scaling_table_and_json():
    args = ("bench", "small", "--robots", "1,2", "--perception", "ideal", "--steps", "2")
    r = run(*args, "--json")
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["scenario"]["robots"] == [1, 2]
    one, two = res["runs"]
    assert (one["scenario"]["robots"], two["scenario"]["robots"]) == (1, 2)
    assert two["robot_camera_frames"] == 2 * one["robot_camera_frames"] > 0
    for run_ in res["runs"]:
        assert run_["real_time_factor"] > 0 and run_["peak_memory_mib"] > 0
        frames = run_["robot_camera_frames"]
        for name, ms in run_["ms_per_robot_frame"].items():
            assert abs(ms - 1e3 * run_["stages"][name]["total_s"] / frames) < 1e-9
    table = run(*args)
    assert table.returncode == 0, table.stderr
    lines = table.stdout.splitlines()
    assert lines[1].split() == ["robots", "1", "2"]
    assert any(line.startswith("real-time factor") for line in lines)
    assert any(line.strip().startswith("physics") for line in lines)


def test_bad_team_sizes_are_one_line():
    for bad in ("0,4", "4,x", "13"):
        r = run("bench", "small", "--robots", bad, "--steps", "1")
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--robots" in r.stderr, r.stderr
