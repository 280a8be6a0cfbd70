import pytest

from testbed import config
from testbed.config import ConfigError


def test_shipped_worlds_load():
    for name in ("warehouse", "small"):
        cfg = config.load(name)
        assert cfg.world.name == name
    wh = config.load("warehouse").world
    assert wh.size == (30.0, 20.0) and wh.targets.count >= 10


def test_overrides_and_layers(tmp_path):
    layer = tmp_path / "layer.yaml"
    layer.write_text("noise: {scale: 2.5}\nchannel: {bmax_bits: 1000}\n")
    cfg = config.load("small", [str(layer)], ["robots=3", "coordination.alpha=0.5", "world.targets.count=2"])
    assert cfg.noise.scale == 2.5 and cfg.channel.bmax_bits == 1000
    assert cfg.run.robots == 3 and cfg.coordination.alpha == 0.5 and cfg.world.targets.count == 2


@pytest.mark.parametrize("sets, words", [
    (["noise.bogus=1"], "unknown config key: noise.bogus"),
    (["run.robots=0"], "run.robots"),
    (["run.robots=many"], "run.robots"),
    (["world.depot=[0,0,40,1]"], "depot"),
    (["world.targets.fixed=[[50,1]]"], "outside the boundary"),
    (["rates.step_s=0.01"], "step_s"),
    (["nonsense"], "key=value"),
])
def test_bad_values_give_one_line(sets, words):
    with pytest.raises(ConfigError) as e:
        config.load("small", overrides=sets)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_yaml_syntax_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("world: {name: x\n  size: [1, 2\n")
    with pytest.raises(ConfigError) as e:
        config.load(str(bad))
    assert "YAML syntax error" in str(e.value) and "\n" not in str(e.value)


def test_unknown_world():
    with pytest.raises(ConfigError, match="unknown world 'nope'"):
        config.load("nope")


def test_dump_round_trips():
    cfg = config.load("warehouse", overrides=["noise.scale=3"])
    again = config.validate(__import__("yaml").safe_load(config.dump(cfg)))
    assert again == cfg
