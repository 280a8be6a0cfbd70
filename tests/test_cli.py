import re
import subprocess
import sys
from pathlib import Path

import pytest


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
    assert "pybullet build time" not in r.stdout + r.stderr


def test_a_semantic_run_prints_its_channel_in_one_line_each(tmp_path):
    r = run("run", "small", "--mode", "semantic", "--perception", "ideal", "--steps", "8",
            "--set", "channel.loss=0.5", "--out", str(tmp_path / "s"))
    assert r.returncode == 0, r.stderr
    lines = {line.split()[0]: line.split(None, 1)[1] for line in r.stdout.splitlines() if line.strip()}
    assert "heartbeat" in lines["comm_latency_steps"] and lines["comm_dropped"] == "none"
    assert lines["comm_lost"].startswith("lost:loss ")


def test_bare_command_prints_help_exit_0():
    r = run()
    assert r.returncode == 0 and r.stdout.startswith("Usage:") and "sweep" in r.stdout and not r.stderr


def _options(cmd, ctx):
    import click

    for p in cmd.params:
        if isinstance(p, click.Option) and p.name not in ("help", "version"):
            yield cmd, ctx, p
    for sub in getattr(cmd, "commands", {}).values():
        yield from _options(sub, click.Context(sub, info_name=sub.name, parent=ctx))


def test_every_option_has_help_and_shows_its_default():
    import click

    from testbed.cli.main import cli

    root = click.Context(cli, info_name="testbed", show_default=True)
    for cmd, ctx, opt in _options(cli, root):
        where = f"{ctx.command_path} {opt.opts[0]}"
        assert opt.help, f"{where} has no help text"
        if not (opt.is_flag or opt.multiple or opt.required):
            assert "default:" in opt.get_help_record(ctx)[1], f"{where} does not show its default"


def test_dry_run_says_50_runs_and_writes_nothing(tmp_path):
    r = run("sweep", "--preset", "pose-noise", "--dry-run", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "50 runs on warehouse" in r.stdout and "noise.scale: 0, 0.5, 1, 2, 4" in r.stdout
    assert "CPU time, estimated" in r.stdout and "pybullet" not in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_list_presets_and_preset_choice():
    from testbed.experiments.sweep import preset_names

    r = run("sweep", "--list-presets")
    assert r.returncode == 0
    lines = {line.split()[0]: line for line in r.stdout.splitlines()}
    assert set(lines) == set(preset_names()) and "50 runs" in lines["pose-noise"]
    bad = run("sweep", "--preset", "pose-nose")
    assert bad.returncode == 2 and "pose-noise" in bad.stderr and "Traceback" not in bad.stderr


def test_config_lists_keys_with_type_default_and_meaning():
    r = run("config", "noise")
    assert r.returncode == 0
    assert "noise.scale  float >= 0  [default: 1.0]" in r.stdout
    assert "multiplies every odometry and sensor noise term" in r.stdout
    assert all(line.startswith(("noise.", "    ")) for line in r.stdout.splitlines())
    small = run("config", "run.max_steps", "--world", "small")
    assert small.stdout.startswith("run.max_steps  int >= 1  [default: 400]")
    bad = run("config", "chanel")
    assert bad.returncode == 2 and "did you mean channel?" in bad.stderr


@pytest.mark.parametrize("key, near", [("noise.scal", "noise.scale"), ("chanel.loss", "channel"),
                                       ("loss", "channel.loss"), ("run.robts", "run.robots")])
def test_unknown_key_suggests_the_nearest(key, near):
    from testbed import config
    from testbed.config import ConfigError

    with pytest.raises(ConfigError, match=rf"did you mean {re.escape(near)}\?"):
        config.load("small", overrides=[f"{key}=1"])


def test_unknown_key_in_a_yaml_file_suggests_the_nearest(tmp_path):
    from testbed import config
    from testbed.config import ConfigError

    (tmp_path / "c.yaml").write_text("noise: {scael: 2}\n")
    with pytest.raises(ConfigError, match=r"noise.scael: unknown key \(did you mean noise.scale\?\)"):
        config.load("small", [str(tmp_path / "c.yaml")])


def test_pybullet_banner_is_silenced_once_testbed_is_imported():
    r = subprocess.run([sys.executable, "-c", "import testbed, pybullet; print(pybullet.isNumpyEnabled() in (0, 1))"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "True" and r.stderr == "", r.stderr


def test_edges_train_writes_to_the_user_folder_by_default(monkeypatch, tmp_path):
    from click.testing import CliRunner

    from testbed.cli.edges_cmd import edges
    from testbed.edge_training import train as edge_train

    got = {}
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    monkeypatch.setattr(edge_train, "train", lambda **kw: got.update(kw))   # no training in a unit test
    result = CliRunner().invoke(edges, ["train", "--images", "2"])
    assert result.exit_code == 0, result.output
    assert Path(got["out"]) == tmp_path / "testbed" / "pidinet_tiny_sim.pt"
    assert Path(got["out"]) != edge_train.DEFAULT_OUT
