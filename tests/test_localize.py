"""Short runs of the localization benchmark on `small` (the warehouse run is a benchmark)."""
from testbed.estimation.localize_bench import run_localize


def test_noiseless_estimate_follows_the_truth():
    s = run_localize("small", seeds=(0,), overrides=["noise.scale=0"], route_m=15.0, echo=None)
    m = s["median"]
    assert m["ate_odom_m"] < 0.01 and m["ate_ekf_m"] < 0.01


def test_ekf_beats_odometry_at_nominal_noise():
    s = run_localize("small", seeds=(0,), route_m=15.0, echo=None)
    assert s["per_seed"][0]["ate_ekf_m"] <= 1.1 * s["per_seed"][0]["ate_odom_m"]
