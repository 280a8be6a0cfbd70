import numpy as np
import pytest

from testbed import config
from testbed.config import ConfigError
from testbed.sim.layout import generate, rect_distance


def test_same_seed_same_layout():
    w = config.load("warehouse").world
    a = generate(w, 6, np.random.default_rng(3))
    b = generate(w, 6, np.random.default_rng(3))
    c = generate(w, 6, np.random.default_rng(4))
    assert a.targets == b.targets and a.boxes == b.boxes
    assert a.targets != c.targets


def test_targets_clear_of_obstacles_and_inside():
    w = config.load("warehouse").world
    L = generate(w, 6, np.random.default_rng(0))
    assert len(L.targets) == w.targets.count
    for x, y, _ in L.targets:
        assert 0 < x < 30 and 0 < y < 20
        assert all(rect_distance(x, y, r) >= w.targets.clearance for r in L.footprints)


def test_start_inside_obstacle_is_rejected():
    cfg = config.load("small", overrides=["world.boxes=[{x: 3, y: 3, sx: 1, sy: 1}]",
                                          "world.starts=[{x: 3, y: 3}, {x: 1, y: 4}]"])
    with pytest.raises(ConfigError, match="inside an obstacle"):
        generate(cfg.world, 2, np.random.default_rng(0))


def test_world_uses_the_configured_solver_iterations():
    import pybullet as p

    from testbed.sim.world import SimWorld
    cfg = config.load("small", overrides=["rates.physics_solver_iterations=37"])
    world = SimWorld(cfg.world, generate(cfg.world, 1, np.random.default_rng(0)), cfg.rates.physics_hz,
                     solver_iterations=cfg.rates.physics_solver_iterations)
    try:
        got = p.getPhysicsEngineParameters(physicsClientId=world.client)["numSolverIterations"]
    finally:
        world.close()
    assert got == 37
