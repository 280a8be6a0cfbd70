"""`testbed reproduce --set`: keys reach every run, the comparison's own keys are refused, bad
input is one line and exit 2 with nothing written, and the table names the channel."""
import pytest

from testbed import config
from testbed.config import ConfigError
from testbed.experiments import reproduce as rp
from testbed.experiments import sweep as sw


class Stop(Exception):
    pass


def _spec_of(monkeypatch, tmp_path, **kw):
    seen = []

    def fake_run_sweep(spec, *a, **k):
        seen.append(spec)
        raise Stop
    monkeypatch.setattr(sw, "run_sweep", fake_run_sweep)
    with pytest.raises(Stop):
        rp.reproduce(tmp_path / "out", progress=False, **kw)
    return seen[0]


def test_set_reaches_every_run(monkeypatch, tmp_path):
    spec = _spec_of(monkeypatch, tmp_path, overrides=["channel.backend=ns3", "channel.ns3_rate=DsssRate2Mbps"],
                    bounds=True, seeds=1)
    assert spec.base["channel.backend"] == "ns3" and spec.base["channel.ns3_rate"] == "DsssRate2Mbps"
    assert all(p.params["channel.backend"] == "ns3" for p in sw.points(spec))
    assert spec.grid["run.mode"] == ["semantic", "raw", "oracle", "none"]


@pytest.mark.parametrize("item", ["mode=raw", "robots=3", "run.seed=2", "perception.mode=realistic"])
def test_the_comparisons_own_keys_are_refused(item):
    with pytest.raises(ConfigError, match="not by --set"):
        rp.parse_overrides([item])


def test_channel_line_names_the_backend():
    builtin = config.load("warehouse")
    ns3 = config.load("warehouse", overrides=["channel.backend=ns3"])
    assert rp.channel_line(builtin).startswith("channel: built-in, B_max 700000")
    assert rp.channel_line(ns3).startswith("channel: ns-3 802.11b at DsssRate1Mbps")


@pytest.mark.parametrize("item, words", [("channel.no_such_key=1", "no_such_key"),
                                         ("channel.ns3_rate=Fast", "ns3_rate"),
                                         ("run.mode=raw", "not by --set"),
                                         ("novalue", "key=value")])
def test_bad_set_is_one_line_and_writes_nothing(tmp_path, capsys, item, words):
    from testbed.cli.main import main

    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_:
        main(["reproduce", "--seeds", "1", "--out", str(out), "--set", item])
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and "\n" not in err and words in err and "Traceback" not in err
    assert not out.exists()
