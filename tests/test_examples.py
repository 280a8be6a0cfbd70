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


def test_tdma_channel_defers_what_exceeds_a_slot():
    Tdma = plugins.CHANNELS.get("examples.tdma:Tdma")
    # two robots, 100 kbit slots: a raw frame (136 kbit) takes more than one robot's slot
    ep = Episode(short("channel.model=examples.tdma:Tdma", "channel.bmax_bits=200000", mode="raw"))
    m = ep.run().metrics
    ch = ep.radio.channel
    assert isinstance(ch, Tdma) and ch.slot_bits == 100_000
    assert m["steps"] == 40 and m["comm_bits"] > 0 and ch.deferred > 0
    assert m["comm_latency_steps"]["raw"] >= 1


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
