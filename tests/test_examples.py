"""The worked extensions in examples/ run a mission in the testbed unchanged: a policy and a
channel model defined outside the package, selected by `module:Class`."""
import os
import subprocess
import sys

import pytest

from testbed import config, plugins
from testbed.episode import Episode

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(autouse=True)
def repo_cwd(monkeypatch):
    monkeypatch.chdir(REPO)   # `examples.x:Cls` resolves from the current directory, as for a user


def short(*sets, **run):
    return config.load("small", overrides=["perception.mode=ideal", "run.stop_when_done=false", *sets],
                       max_steps=40, seed=0, **run)


def test_objects_only_policy_sends_no_scene():
    ObjectsOnly = plugins.MODES.get("examples.objects_only:ObjectsOnly")
    ep = Episode(short(mode="examples.objects_only:ObjectsOnly"))
    m = ep.run().metrics
    assert isinstance(ep.mode, ObjectsOnly) and ep.mode.frames_seen > 0
    assert m["steps"] == 40 and m["mode"] == "examples.objects_only:ObjectsOnly"
    assert m["comm_bits"] > 0 and "objects" in m["comm_bits_by_kind"]
    assert not {"anchors", "edges"} & set(m["comm_bits_by_kind"])
    assert ep.edge_front_end is None


def test_tdma_channel_carries_the_semantic_mode():
    Tdma = plugins.CHANNELS.get("examples.tdma:Tdma")
    ep = Episode(short("channel.model=examples.tdma:Tdma", mode="semantic"))
    m = ep.run().metrics
    ch = ep.radio.channel
    assert isinstance(ch, Tdma) and ch.slot_bits == ep.cfg.channel.bmax_bits // ep.cfg.run.robots
    assert m["steps"] == 40 and m["comm_bits"] > 0 and ch.sent > 0
    assert m["comm_lost"].get("lost:slot", 0) == ch.slot_losses * (len(ep.agents) - 1)


def test_cli_runs_a_mode_from_outside_the_package(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "testbed", "run", "small", "--mode", "examples.objects_only:ObjectsOnly",
                        "--perception", "ideal", "--steps", "5", "--no-plot", "--out", str(out)],
                       cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (out / "metrics.json").is_file()


def test_unknown_mode_is_one_line_and_exit_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "testbed", "run", "small", "--mode", "semantik", "--out", str(tmp_path / "x")],
                       cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "unknown mode 'semantik'" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "x").exists()
