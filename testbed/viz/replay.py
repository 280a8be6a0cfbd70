"""episode.rrd from a finished run's tables (`testbed replay RUN_DIR`), for runs not recorded
live: the world from layout.json, poses, filter boxes, states, events and object tables from
trace.parquet and entities.parquet, the team's bits and packet outcomes from packets.parquet.
Camera frames, edge maps and anchors are not in the tables: only a live recording has them.
Bits are by message kind (semantic, claim, status, heartbeat, raw) here, by message section
(header, edges, anchors, ...) in a live recording."""
from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from testbed import tables
from testbed.viz.run_tables import RunTables


def _packets_at(run: RunTables, step: int) -> tuple[dict, dict]:
    """Bits on the air by kind (each packet once, whatever its receivers) and outcomes by kind
    of outcome (one per receiver's copy; a dropped message once)."""
    pk = run.packets
    idx = run.rows(pk, step)
    bits, outcomes, seen = Counter(), Counter(), set()
    for k in idx:
        outcome = str(pk["outcome"][k])
        outcomes[outcome] += 1
        pid = int(pk["pid"][k])
        if pid >= 0 and pid not in seen:
            seen.add(pid)
            bits[str(pk["kind"][k])] += int(pk["bits"][k])
    bits["total"] = sum(bits.values())
    return bits, outcomes


def write_rrd(run: RunTables, path: Path) -> Path:
    from testbed.viz.rerun_log import RerunLog

    lg = RerunLog(path, robot_radius=run.cfg.robot.radius)
    lg.at(0, 0.0)
    lg.world(run.layout, run.models, run.cfg.world.wall_height)
    track = run.target_track()
    tr, ent = run.trace, run.entities
    kinds = sorted(set(str(k) for k in run.packets.get("kind", [])))
    states: dict[int, str] = {}
    shared = bool(ent) and bool(np.any(ent["robot"] == -1))
    for step in run.steps:
        rows = run.robot_rows(int(step))
        t = float(tr["t"][next(iter(rows.values()))])
        lg.at(int(step), t)
        track.advance(int(step))
        lg.targets([(x, y, 0.125) for x, y in track.xy], track.labels)
        for i, k in rows.items():
            lg.pose(i, "true", tr["x_true"][k], tr["y_true"][k], tr["yaw_true"][k])
            lg.pose(i, "est", tr["x_est"][k], tr["y_est"][k], tr["yaw_est"][k])
            lg.cov(i, tr["x_est"][k], tr["y_est"][k], tr["sd_x_est"][k], tr["sd_y_est"][k])
            text = f"{tr['state'][k]}:{tr['target'][k]}:{tr['carrying'][k]}"
            if states.get(i) != text:
                states[i] = text
                lg.state(i, str(tr["state"][k]), int(tr["target"][k]), bool(tr["carrying"][k]))
            lg.events(i, tables.event_strings(tr["events"][k]))
        if ent:
            idx = run.rows(ent, int(step))
            for r in [-1] if shared else rows:   # oracle: one table, logged as robot 0's
                pick = idx[ent["robot"][idx] == r]
                lg.objects(max(r, 0), ent["entity"][pick], ent["label"][pick], ent["x"][pick], ent["y"][pick],
                           tables.codes(ent["status"][pick], tables.ENTITIES["status"]))
        if run.packets:
            bits, outcomes = _packets_at(run, int(step))
            lg.bits({k: bits.get(k, 0) for k in kinds + ["total"]})
            lg.packets(outcomes or {"delivered": 0})
    lg.close()
    return Path(path)
