"""Short runs of the localization benchmark on `small` (the warehouse run is a benchmark,
`testbed localize warehouse`, not a test)."""
import math

import numpy as np

from testbed.benchmarks.localize import lanes, route_waypoints, run_localize

ROUTE_M = 15.0


def test_route_snakes_through_the_lanes():
    from testbed import config

    cfg = config.load("warehouse")
    ys, xw, xe = lanes(cfg.world)
    assert len(ys) == cfg.world.shelves.rows + 1          # below, between and above the rows
    assert np.allclose(np.diff(ys), cfg.world.shelves.spacing)
    wps = route_waypoints(cfg.world, (2.0, 4.3))
    length = sum(math.dist(a, b) for a, b in zip(wps[:-1], wps[1:]))
    assert length > 100.0 and xw < cfg.world.shelves.x0 and xe > cfg.world.shelves.x1


def test_noiseless_estimate_follows_the_truth():
    # The defaults: the gyro's heading, the wheels' distance, 50 solver iterations (4 mm).
    s = run_localize("small", seeds=(0,), overrides=["noise.scale=0"], route_m=ROUTE_M, echo=None)
    m = s["per_seed"][0]
    assert m["distance_m"] > 0.85 * ROUTE_M and m["frames"] > 40
    assert m["ate_dead_reckoning_m"] < 0.007 and m["ate_ekf_m"] < 0.007
    # the wheels alone skid in turns (9 mm): the gyro sees the true turn
    assert m["ate_odom_m"] > 1.5 * m["ate_dead_reckoning_m"]


def test_without_a_gyro_the_filter_predicts_with_the_wheels():
    s = run_localize("small", seeds=(0,), overrides=["noise.scale=0", "sensors.gyro.enabled=false"],
                     route_m=ROUTE_M, echo=None)
    m = s["per_seed"][0]
    assert m["ate_dead_reckoning_m"] == m["ate_odom_m"] < 0.015
    assert m["ate_ekf_m"] < 0.015


def test_ekf_not_worse_than_odometry_at_nominal_noise():
    # 40 m: over the first 15 m the odometry has not drifted past ICP's map error yet. Five
    # seeds' median ratio: on one 40 m route the EKF and the dead reckoning trade places by
    # chance (seed 0: 1.05 without the heading's turn term, 1.67 with it; the median 0.93 / 0.97).
    s = run_localize("small", seeds=(0, 1, 2, 3, 4), route_m=40.0, echo=None)
    for m in s["per_seed"]:
        assert m["accepted"] > 0.5 * m["frames"]
        assert m["ate_ekf_m"] < m["ate_odom_m"]
    ratio = [m["ate_ekf_m"] / m["ate_dead_reckoning_m"] for m in s["per_seed"]]
    assert np.median(ratio) <= 1.1


def test_running_ate_is_the_rms_of_the_samples():
    from testbed.estimation.ate import RunningAte, ate_rmse

    rng = np.random.default_rng(0)
    true = rng.normal(0, 5, (500, 2))
    est = {k: true + rng.normal(0, s, (500, 2)) for k, s in (("a", 0.1), ("b", 0.5))}
    run = RunningAte(("a", "b"))
    assert run.rmse() == {}
    for i in range(500):
        run.add(true[i], est["a"][i], est["b"][i])
    got = run.rmse()
    for k in ("a", "b"):
        assert math.isclose(got[k], ate_rmse(true, est[k]), rel_tol=1e-12)


def test_the_icp_increment_std_follows_the_noise_above_nominal():
    from testbed.estimation.settings import EstimationConfig

    est = EstimationConfig(icp_rel_sigma_xy=0.02)
    assert est.for_noise(2.0).icp_rel_sigma_xy == 0.04
    assert est.for_noise(1.0).icp_rel_sigma_xy == est.for_noise(0.0).icp_rel_sigma_xy == 0.02  # sampling error stays
    off = EstimationConfig(icp_rel_sigma_xy=0.02, icp_sigma_follows_noise=False)
    assert off.for_noise(3.0).icp_rel_sigma_xy == 0.02


def test_the_turn_term_follows_the_gyro_s_noise_at_every_scale():
    from testbed.estimation.settings import EstimationConfig

    est = EstimationConfig(heading_turn_std=0.005)
    assert est.for_noise(2.0).heading_turn_std == 0.01 and est.for_noise(0.0).heading_turn_std == 0.0
    assert est.for_noise(1.0).heading_turn_std == 0.005


def test_each_robot_s_filter_runs_with_the_settings_for_its_noise():
    from testbed import config
    from testbed.episode import Episode

    cfg = config.load("small", overrides=["noise.scale=2.0", "perception.mode=realistic"],
                      mode="oracle", robots=1)
    ep = Episode(cfg)
    assert ep.sensing[0].loc.cfg.icp_rel_sigma_xy == 2 * cfg.estimation.icp_rel_sigma_xy
