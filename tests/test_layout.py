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


TEAM_SIZES = {"warehouse": (1, 2, 4, 6, 8, 12), "small": (1, 2, 4, 6, 8)}  # 12 do not fit small's start column


@pytest.mark.parametrize("world", sorted(TEAM_SIZES))
@pytest.mark.parametrize("seed", [0, 1, 5])
def test_team_size_does_not_move_obstacles_or_targets(world, seed):
    from testbed.sim.seeds import Seeds

    w = config.load(world).world
    layouts = {n: generate(w, n, Seeds.split(seed, n).world) for n in TEAM_SIZES[world]}
    first = layouts[TEAM_SIZES[world][0]]
    for n, L in layouts.items():
        assert L.targets == first.targets, f"{world} seed {seed}: {n} robots moved the targets"
        assert L.boxes == first.boxes, f"{world} seed {seed}: {n} robots moved the obstacles"
        assert len(L.starts) == n
        for s in L.starts:   # the starts still lie in free space
            assert all(rect_distance(s.x, s.y, r) >= 0.35 for r in L.footprints)


def test_listed_starts_keep_their_area_clear_for_any_team():
    starts = "world.starts=[{x: 1, y: 4}, {x: 1, y: 5}, {x: 1, y: 6}]"
    w = config.load("small", overrides=[starts]).world
    one, three = (generate(w, n, np.random.default_rng(2)) for n in (1, 3))
    assert one.targets == three.targets and one.boxes == three.boxes
    assert len(one.starts) == 1 and len(three.starts) == 3


def test_run_folders_of_4_and_12_robots_hold_the_same_world(tmp_path):
    """What a user compares: the layout.json of two warehouse runs of one seed, 4 and 12 robots."""
    import json

    from testbed.cli.main import main

    worlds = {}
    for n in (4, 12):
        out = tmp_path / f"r{n}"
        main(["run", "warehouse", "--robots", str(n), "--seed", "3", "--steps", "1", "--mode", "none",
              "--perception", "ideal", "--no-plot", "--out", str(out)])
        worlds[n] = json.loads((out / "layout.json").read_text())
    assert len(worlds[12]["starts"]) == 12 and len(worlds[4]["starts"]) == 4
    for key in ("boxes", "footprints", "targets", "models", "depot", "size"):
        assert worlds[4][key] == worlds[12][key], key
