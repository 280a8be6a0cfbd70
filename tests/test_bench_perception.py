"""`testbed bench perception`: the structure of its figures and its table (no timing
assertions: this machine is shared), and the plain `testbed bench` invocation still works."""
import json
import subprocess
import sys

STAGES = ["render", "edges 256x256", "edges 128x96", "anchors", "detection"]


def run(*args):
    return subprocess.run([sys.executable, "-m", "testbed", *args], capture_output=True, text=True, timeout=600)


def test_bench_perception_table_and_json(tmp_path):
    out = tmp_path / "bench" / "perception.json"
    r = run("bench", "perception", "small", "--robots", "2", "--poses", "1", "--repeats", "2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    for name in STAGES:
        assert name in r.stdout
    assert "batched x2" in r.stdout and "target 20 ms" in r.stdout and "render" in r.stdout.splitlines()[-1]
    res = json.loads(out.read_text())
    s = res["scenario"]
    assert (s["world"], s["robots"], s["poses"], s["repeats"]) == ("small", 2, 1, 2)
    assert s["camera"] == "128x96" and s["edge_input"] == "256x256" and s["torch_threads"] >= 1
    assert len(s["load_average"]) == 2 and "load average" in r.stdout
    other = s["edge_precision_other"]   # bfloat16 where the CPU has it natively
    assert s["edge_precision"] == "float32" and other in (None, "bfloat16")
    backend_other = s["edge_backend_other"]   # OpenVINO beside torch where it is installed
    assert s["edge_backend"] in ("torch", "openvino") and backend_other in (None, "torch", "openvino")
    both = [f"edges 256x256 {backend_other}", f"edges 128x96 {backend_other}"] if backend_other else []
    assert list(res["stages"]) == STAGES[:3] + both + ([f"edges 256x256 {other}"] if other else []) + STAGES[3:]
    if backend_other:
        assert f"ms through {backend_other}" in r.stdout
    if other:
        assert f"ms in {other}" in r.stdout
    for st in res["stages"].values():
        assert st["single"]["samples"] == 2 * 1 * 2 and st["batched"]["samples"] == 2 * 1
        for t in st.values():
            assert 0 < t["min_ms"] <= t["median_ms"] <= t["max_ms"]


def test_plain_bench_keeps_its_invocation():
    r = run("bench", "small", "--robots", "1", "--steps", "1")
    assert r.returncode == 0, r.stderr
    assert "scenario: small, 1 robots" in r.stdout and "real-time factor" in r.stdout
