"""Whole-trace checks of the shared scene (statuses never go backwards on any robot; no
duplicate entity outlives 20 steps) on hand-made entity logs, the entity log itself, and a
short episode that writes entities.parquet and the scene snapshots."""
from types import SimpleNamespace

import numpy as np
import pyarrow.parquet as pq

from testbed import config
from testbed.report import html
from testbed.runner import run_to_dir
from testbed.scoring.entity_log import COLUMNS, EntityLog
from testbed.scoring.trace_checks import (
    max_duplicate_lifetime_steps,
    object_error_mission_m,
    status_regressions,
    trace_metrics,
)
from testbed.types import Entity, Status

U, C, K, D = (int(s) for s in Status)   # unassigned, claimed, carried, delivered


def log(rows):
    """Columns from (step, robot, entity, status, truth) rows."""
    cols = {c: [] for c in COLUMNS}
    for step, robot, eid, status, truth in rows:
        for c, v in zip(("step", "robot", "entity", "status", "truth"), (step, robot, eid, status, truth)):
            cols[c].append(v)
        cols["label"].append("red")
        cols["x"].append(0.0)
        cols["y"].append(0.0)
        cols["claimer"].append(-1)
        cols["gone"].append(False)
        cols["error"].append(0.1 * eid if truth >= 0 else float("nan"))
    return cols


# ---------------------------------------------------------------- status regressions

def test_monotone_statuses_have_no_regression():
    rows = [(s, 0, 1, st, 0) for s, st in enumerate([U, U, C, K, K, D], 1)]
    rows += [(s, 1, 1, st, 0) for s, st in enumerate([U, C, C, D], 1)]
    assert status_regressions(log(rows)) == 0


def test_a_status_going_back_is_counted_once_per_robot_and_target():
    rows = [(s, 0, 1, st, 0) for s, st in enumerate([U, C, K, C, U, K], 1)]   # goes back twice
    rows += [(s, 1, 1, st, 0) for s, st in enumerate([U, C, K, D], 1)]         # another robot: fine
    rows += [(s, 1, 2, st, 1) for s, st in enumerate([C, U], 1)]               # robot 1, target 1: back
    assert status_regressions(log(rows)) == 2


def test_regression_across_a_merge_follows_the_true_target():
    # entity 5 is carried; a merge leaves the target known as entity 3, but only "claimed":
    # no entity id goes backwards, the target does
    rows = [(1, 0, 5, K, 2), (1, 0, 3, U, 2), (2, 0, 3, C, 2)]
    assert status_regressions(log(rows)) == 1


def test_merge_keeping_the_maximum_is_not_a_regression():
    # a duplicate (3, unassigned) of a claimed target (5); merged into 3 as claimed
    rows = [(1, 0, 5, C, 2), (2, 0, 5, C, 2), (2, 0, 3, U, 2), (3, 0, 3, C, 2), (4, 0, 3, K, 2)]
    assert status_regressions(log(rows)) == 0


def test_absence_and_unmatched_entities_are_not_statuses():
    rows = [(1, 0, 1, K, 0), (3, 0, 1, K, 0),          # step 2: not held (skipped)
            (1, 0, 9, D, -1), (2, 0, 9, U, -1)]        # no true target: ignored
    assert status_regressions(log(rows)) == 0
    m = trace_metrics(log([]))
    assert (m["status_regressions"], m["max_duplicate_lifetime_steps"]) == (0, 0)
    assert np.isnan(m["object_error_mission_m"])


# ---------------------------------------------------------------- duplicate lifetime

def test_long_duplicate_is_measured_from_the_second_report():
    rows = [(s, 0, 1, U, 0) for s in range(1, 41)]
    rows += [(s, 0, 2, U, 0) for s in range(10, 36)]   # second entity held over steps 10..35
    assert max_duplicate_lifetime_steps(log(rows)) == 26


def test_duplicate_stretches_break_and_are_per_robot():
    rows = [(s, 0, 1, U, 0) for s in range(1, 11)]
    rows += [(s, 0, 2, C, 0) for s in (1, 2, 3, 5, 6)]          # stretches of 3 and 2 steps
    rows += [(s, 1, 1, U, 0) for s in range(1, 11)]             # robot 1 holds one of each:
    rows += [(s, 1, 7, U, 1) for s in range(1, 11)]             # no duplicate
    rows += [(s, 2, 1, U, 0) for s in range(1, 11)]             # robot 2: the same target under
    rows += [(s, 2, 4, U, -1) for s in range(1, 11)]            # an id matched to no target
    assert max_duplicate_lifetime_steps(log(rows)) == 3


def test_delivered_entities_are_not_duplicates():
    rows = [(s, 0, 1, D, 0) for s in range(1, 31)] + [(s, 0, 2, U, 0) for s in range(1, 31)]
    rows += [(s, 0, 3, U, 1) for s in range(1, 31)] + [(s, 0, 4, K, 1) for s in range(5, 9)]
    assert max_duplicate_lifetime_steps(log(rows)) == 4


def test_an_entity_known_to_be_gone_is_no_duplicate():
    rows = [(s, 0, 1, C, 0) for s in range(1, 41)] + [(s, 0, 2, U, 0) for s in range(1, 41)]
    cols = log(rows)
    assert max_duplicate_lifetime_steps(cols) == 40
    cols["gone"] = [eid == 1 and step > 10 for step, eid in zip(cols["step"], cols["entity"])]
    assert max_duplicate_lifetime_steps(cols) == 10   # the robot looked at step 11: not there


def test_mission_object_error_scores_what_could_still_be_acted_on():
    # errors are 0.1 x the entity id (log()): ids 1 and 2 count, not the load (3), the gone
    # entity (4) or the entity of no target (5)
    rows = [(1, 0, 1, U, 0), (1, 0, 2, C, 1), (1, 0, 3, K, 2), (2, 0, 4, U, 0), (2, 0, 5, U, -1),
            (2, 1, 2, U, 1)]
    cols = log(rows)
    cols["gone"] = [eid == 4 for eid in cols["entity"]]
    assert object_error_mission_m(cols) == np.median([0.1, 0.2, 0.2])
    assert np.isnan(object_error_mission_m(log([(1, 0, 3, K, 0)])))
    assert trace_metrics(cols)["object_error_mission_m"] == object_error_mission_m(cols)


# ---------------------------------------------------------------- the entity log

def agent(rid, objects):
    return SimpleNamespace(id=rid, know=SimpleNamespace(objects=objects))


def table(*ents, gone=()):
    return SimpleNamespace(entities={e.id: e for e in ents}, gone=set(gone))


def ent(eid, label, x, y, status=Status.UNASSIGNED, claimer=-1):
    return Entity(eid, label, x, y, 0.0, 0.0, 0.1, status, claimer)


def test_entity_log_matches_by_label_and_gate_once_per_entity(tmp_path):
    el = EntityLog(["red", "blue"], gate_m=1.0)
    truth = np.array([[1.0, 1.0, 0.1], [5.0, 5.0, 0.1]])
    red = ent(1, "red", 1.3, 1.0)
    mine = table(red, ent(2, "red", 5.0, 5.0), ent(3, "blue", 5.2, 5.0), ent(4, "blue", 9.0, 9.0))
    el.record(1, [agent(0, mine)], truth, [True, True])
    assert el.columns["truth"] == [0, -1, 1, -1]   # wrong label, beyond the gate: no target
    np.testing.assert_allclose(el.columns["error"], [0.3, np.nan, 0.2, np.nan])
    # the red target is carried away: its resting place stays, and so does a carried entity's truth
    red.status = Status.CARRIED
    red.x, red.y = 8.0, 8.0                        # e.g. moved to a silent carrier's last place
    el.record(2, [agent(0, mine)], np.array([[3.0, 3.0, 0.5], [5.0, 5.0, 0.1]]), [False, True])
    assert el.columns["truth"][4:] == [0, -1, 1, -1]
    assert el.columns["error"][4] == np.hypot(7.0, 7.0)   # from where the target last lay
    # a merge re-keys the object under a lower id; a box pushed away is seen anew beside it
    del mine.entities[1]
    red.id, red.status = 0, Status.UNASSIGNED
    mine.entities[0] = red
    mine.entities[5] = ent(5, "red", 3.2, 3.0)
    el.record(3, [agent(0, mine)], np.array([[3.0, 3.0, 0.1], [5.0, 5.0, 0.1]]), [True, True])
    assert el.columns["truth"][8:] == [-1, 1, -1, 0, 0]   # both entities stand for target 0
    el.write(tmp_path / "entities.parquet")
    t = pq.read_table(tmp_path / "entities.parquet").to_pydict()
    assert t["step"] == [1] * 4 + [2] * 4 + [3] * 5 and set(t["robot"]) == {0} and t["status"][4] == Status.CARRIED.name.lower()
    assert set(t) == set(COLUMNS) and not list(tmp_path.glob("*.part"))


def test_shared_table_logged_once_as_robot_minus_one():
    shared = table(ent(1, "red", 1.0, 1.0))
    el = EntityLog(["red"], gate_m=1.0)
    el.record(1, [agent(0, shared), agent(1, shared)], np.array([[1.0, 1.0, 0.0]]), [True])
    assert el.columns["robot"] == [-1] and el.columns["truth"] == [0]
    el.record(2, [agent(0, table(ent(1, "red", 1.0, 1.0))), agent(1, table())], np.array([[1.0, 1.0, 0.0]]), [True])
    assert el.columns["robot"] == [-1, 0]


# ---------------------------------------------------------------- a short episode

def test_short_semantic_episode_writes_log_metrics_and_snapshots(tmp_path):
    cfg = config.load("small", overrides=["perception.mode=ideal", "run.max_steps=22", "run.snapshot_every=5"],
                      mode="semantic")
    out = tmp_path / "run"
    m = run_to_dir(cfg, out)
    assert m["status_regressions"] == 0
    assert 0 <= m["max_duplicate_lifetime_steps"] <= 20
    t = pq.read_table(out / "entities.parquet").to_pydict()
    assert len(t["step"]) > 0 and set(t["robot"]) <= {0, 1} and max(t["truth"]) >= 0
    shots = sorted(p.name for p in out.glob("scene_*.png"))
    assert m["steps"] == 22 and shots == [f"scene_{s:04d}.png" for s in (5, 10, 15, 20, 22)]
    assert all((out / s).stat().st_size > 5000 for s in shots)
    assert not list(out.glob("*.part*"))
    # the report embeds a few per run, evenly spaced, the last included
    page = html.build([out], tmp_path / "report").read_text()
    assert "Scene snapshots" in page
    assert [s for s in shots if s in page] == ["scene_0005.png", "scene_0015.png", "scene_0022.png"]


def test_oracle_episode_logs_the_shared_table_once_and_no_snapshots(tmp_path):
    cfg = config.load("small", overrides=["perception.mode=ideal", "run.max_steps=15"], mode="oracle")
    m = run_to_dir(cfg, tmp_path / "run", plot=False)
    assert m["status_regressions"] == 0
    t = pq.read_table(tmp_path / "run" / "entities.parquet").to_pydict()
    assert set(t["robot"]) == {-1}
    assert not list((tmp_path / "run").glob("scene_*.png"))
