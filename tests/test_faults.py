"""Fault injection on the small world: a robot that dies, and a radio blackout."""
from testbed import config
from testbed.episode import Episode


def run(mode, seed, *sets, steps=250):
    cfg = config.load("small", overrides=["perception.mode=ideal", f"run.max_steps={steps}", *sets], mode=mode, seed=seed)
    return Episode(cfg).run()


def test_dead_robot_claims_lapse_and_every_target_is_delivered_once():
    r = run("oracle", 0, "faults.kill_robot=0", "faults.kill_step=20")
    m = r.metrics
    assert m["completed"] and m["targets_delivered"] == m["targets_total"]
    assert all(s > 0 for s in m["delivery_step"])                  # each delivered, once
    ev = r.trace.columns["events"]
    assert any("killed" in e for e in ev)


def test_semantic_team_survives_a_blackout():
    r = run("semantic", 1, "faults.blackout_start=10", "faults.blackout_end=40")
    assert r.metrics["completed"]


def test_kill_holding_waits_for_a_claim_and_the_team_still_delivers_everything():
    r = run("semantic", 0, "faults.kill_robot=0", "faults.kill_step=1", "faults.kill_holding=true", steps=300)
    ev = [e for es in r.trace.columns["events"] for e in str(es).split(";") if e.startswith("killed")]
    assert len(ev) == 1
    _, held, target = ev[0].split(":")
    assert held in ("fetch", "carry") and int(target) >= 0
    m = r.metrics
    assert m["completed"] and m["targets_delivered"] == m["targets_total"]
    assert all(s > 0 for s in m["delivery_step"])
