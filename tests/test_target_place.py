"""Boxes seen where no target can be: near the depot (delivered ones) or beyond the walls
(seen from a drifted pose). Their detections are dropped before they become entities."""
from types import SimpleNamespace

import pytest

from testbed import config
from testbed.config import ConfigError
from testbed.scene.places import not_a_target_place


@pytest.mark.parametrize("xyz, why", [
    ((2.0, 2.0, 0.1), "depot"),      # parked in the depot
    ((4.2, 2.0, 0.1), "depot"),      # 0.7 m beside it: nearer than any target is placed
    ((-1.5, 3.0, 0.1), "outside"),   # beyond the wall at x = 0
    ((10.0, 20.9, 0.1), "outside"),
    ((4.6, 2.0, 0.1), None),         # 1.1 m beside the depot: a target may lie there
    ((15.0, 10.0, 0.1), None),
    ((29.8, 0.2, 0.1), None),        # in a corner, inside the walls
])
def test_where_no_target_can_be(xyz, why):
    cfg = config.load("warehouse")
    agent = SimpleNamespace(cfg=cfg, depot=cfg.world.depot)
    assert not_a_target_place(agent, xyz) == why


def test_a_fixed_target_near_the_depot_is_a_config_error():
    with pytest.raises(ConfigError, match="depot_clearance_m"):
        config.load("small", overrides=["world.targets.fixed=[[3.0, 1.0]]"])
    config.load("small", overrides=["world.targets.fixed=[[3.0, 1.0]]", "world.depot_clearance_m=0.3"])
