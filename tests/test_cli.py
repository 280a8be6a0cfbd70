import subprocess
import sys


def run(*args, **kw):
    return subprocess.run([sys.executable, "-m", "testbed", *args], capture_output=True, text=True, **kw)


def test_unknown_world_one_line_exit_2(tmp_path):
    r = run("run", "no-such-world", "--out", str(tmp_path / "x"))
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "unknown world" in r.stderr
    assert "Traceback" not in r.stderr + r.stdout
    assert not (tmp_path / "x").exists()


def test_bad_flag_and_bad_value(tmp_path):
    for args in (["run", "small", "--robots", "0"], ["run", "small", "--bogus"],
                 ["run", "small", "--set", "noise.scale=-1"], ["run", "small", "--config", str(tmp_path / "none.yaml")]):
        r = run(*args, "--out", str(tmp_path / "y"))
        assert r.returncode == 2, args
        assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr, (args, r.stderr)
    assert not (tmp_path / "y").exists()


def test_help_is_light():
    code = ("import sys; from testbed.cli.main import cli; "
            "heavy = [m for m in ('torch', 'open3d', 'pybullet', 'kiss_icp') if m in sys.modules]; "
            "print(heavy); sys.exit(1 if heavy else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout
    assert run("--help").returncode == 0


def test_sweep_help_names_every_preset():
    from testbed.experiments.sweep import preset_names

    text = "".join(run("sweep", "--help").stdout.split())   # click may wrap at a hyphen
    assert all(name in text for name in preset_names())


def test_worlds_lists_shipped():
    r = run("worlds")
    assert r.returncode == 0 and "warehouse" in r.stdout and "small" in r.stdout


def test_run_small_end_to_end(tmp_path):
    r = run("run", "small", "--mode", "oracle", "--perception", "ideal", "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    assert "completed" in r.stdout and (tmp_path / "o" / "metrics.json").is_file()


def test_a_semantic_run_prints_its_channel_in_one_line_each(tmp_path):
    r = run("run", "small", "--mode", "semantic", "--perception", "ideal", "--steps", "8",
            "--set", "channel.loss=0.5", "--out", str(tmp_path / "s"))
    assert r.returncode == 0, r.stderr
    lines = {line.split()[0]: line.split(None, 1)[1] for line in r.stdout.splitlines() if line.strip()}
    assert "heartbeat" in lines["comm_latency_steps"] and lines["comm_dropped"] == "none"
    assert lines["comm_lost"].startswith("lost:loss ")
