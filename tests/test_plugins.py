"""The component registries: built-in names, module:Class paths, installed entry points, and
one clear line for a name that selects nothing."""
from importlib.metadata import EntryPoint

import pytest

from testbed import config, plugins
from testbed.config import ConfigError
from testbed.modes.base import Mode
from testbed.modes.semantic import Semantic


def test_builtin_names_resolve_to_their_classes():
    assert plugins.MODES.names()[:4] == ["semantic", "raw", "oracle", "none"]
    assert plugins.MODES.get("semantic") is Semantic
    assert all(issubclass(plugins.MODES.get(n), Mode) for n in ("semantic", "raw", "oracle", "none"))
    from testbed.comms.channel import Channel

    assert plugins.CHANNELS.get("lossy") is Channel
    assert plugins.EDGES.get("canny").__name__ == "CannyEdges"
    assert plugins.DETECTORS.get("ideal").__name__ == "IdealTargets"


def test_module_class_path_resolves():
    assert plugins.MODES.get("testbed.modes.semantic:Semantic") is Semantic
    assert plugins.MODES.problem("testbed.modes.semantic:Semantic") is None


def test_entry_point_plugins_are_listed_and_loaded(monkeypatch):
    ep = EntryPoint("mine", "testbed.modes.raw:Raw", "testbed.modes")
    monkeypatch.setattr(plugins, "entry_points", lambda group: [ep] if group == "testbed.modes" else [])
    assert "mine" in plugins.MODES.names()
    assert plugins.MODES.get("mine").__name__ == "Raw"
    assert config.load("small", mode="mine").run.mode == "mine"


@pytest.mark.parametrize("key, value, words", [
    ("run.mode", "semantik", "unknown mode 'semantik'"),
    ("run.mode", "testbed.modes.semantic:Nope", "cannot load mode"),
    ("channel.model", "nope", "unknown channel model 'nope'"),
    ("perception.edge_front_end", "sobel", "unknown edge front end 'sobel'"),
    ("perception.detector", "yolo", "unknown detector 'yolo'"),
])
def test_unknown_component_is_one_line(key, value, words):
    with pytest.raises(ConfigError) as e:
        config.load("small", overrides=[f"{key}={value}"])
    assert words in str(e.value) and str(e.value).startswith(key) and "\n" not in str(e.value)


def test_colour_detector_under_ideal_perception_is_used():
    from testbed.episode import Episode
    from testbed.perception.detectors import ColourTargets

    cfg = config.load("small", overrides=["perception.mode=ideal", "perception.detector=colour"],
                      mode="none", max_steps=15, seed=0)
    ep = Episode(cfg)
    m = ep.run().metrics
    assert isinstance(ep.sensing[0].targets, ColourTargets)
    # colour blobs placed from depth: off by centimetres, where the mask's placement is exact
    assert m["steps"] == 15 and m["detection_median_error_m"] > 0.01
