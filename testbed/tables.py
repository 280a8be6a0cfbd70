"""Parquet tables a reader understands without the source: every column carries field metadata
(`unit`, `description`), integer codes are stored as dictionary columns of their names (the
same dictionary in every row group), names are plain strings, the trace's events are structured, and the schema metadata names the table and holds the provenance of
the code that wrote it (testbed/provenance.py).

Read the metadata back with `pyarrow.parquet.read_schema(path).field(name).metadata` or
`describe(path)`. The writers (trace, entity log, packet log, results table) keep adding plain
rows; `shape` is applied where a table is finished."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pyarrow as pa

from testbed.types import Status

UNDOCUMENTED = "undocumented column"


@dataclass(frozen=True)
class Col:
    unit: str                              # "" where the column has none (counts, flags, names)
    meaning: str
    names: tuple[str, ...] | None = None   # the names of the integer codes 0, 1, ... (an enum)
    convert: Callable[[list], pa.Array] | None = None   # the written cells -> the stored column


EVENT_TYPE = pa.list_(pa.struct([("kind", pa.string()), ("entity", pa.int64()),
                                 ("dx_m", pa.float32()), ("dy_m", pa.float32())]))


def parse_events(cells: list) -> pa.Array:
    """The trace's per-step event strings ('kind', 'kind:id' or 'fix:dx:dy', ';'-separated) as a
    list of structs per row."""
    out = []
    for cell in cells:
        items = []
        for ev in (cell or "").split(";"):
            if not ev:
                continue
            kind, *args = ev.split(":")
            item = {"kind": kind, "entity": None, "dx_m": None, "dy_m": None}
            if kind == "fix" and len(args) == 2:
                item["dx_m"], item["dy_m"] = float(args[0]), float(args[1])
            elif len(args) == 1:
                item["entity"] = int(args[0])
            items.append(item)
        out.append(items)
    return pa.array(out, EVENT_TYPE)


def event_strings(items) -> list[str]:
    """One trace row's structured events back in their text form ('kind', 'kind:id', 'fix:dx:dy')."""
    out = []
    for ev in items if items is not None else ():
        if ev.get("dx_m") is not None:
            out.append(f"{ev['kind']}:{ev['dx_m']:+.2f}:{ev['dy_m']:+.2f}")
        elif ev.get("entity") is not None:
            out.append(f"{ev['kind']}:{ev['entity']}")
        else:
            out.append(ev["kind"])
    return out


STATUS_NAMES = tuple(s.name.lower() for s in sorted(Status))
ENTITY_ID = "(robot that first saw it << 16) | its track number on that robot"

TRACE = {
    "step": Col("step", "control step (1 s of simulated time each at the default rates)"),
    "t": Col("s", "simulated time at the end of the step"),
    "robot": Col("", "robot index, 0-based"),
    "x_true": Col("m", "true x position (world frame)"),
    "y_true": Col("m", "true y position (world frame)"),
    "yaw_true": Col("rad", "true heading, counter-clockwise from +x"),
    "x_est": Col("m", "estimated x position (the robot's EKF, world frame)"),
    "y_est": Col("m", "estimated y position (the robot's EKF, world frame)"),
    "yaw_est": Col("rad", "estimated heading"),
    "sd_x_est": Col("m", "the EKF's own standard deviation of x (0 with ideal perception)"),
    "sd_y_est": Col("m", "the EKF's own standard deviation of y"),
    "sd_yaw_est": Col("rad", "the EKF's own standard deviation of the heading"),
    "state": Col("", "task state after the step: explore, fetch, carry or idle"),
    "target": Col("", f"entity id the robot pursues, {ENTITY_ID}; -1 none"),
    "target_truth": Col("", "index of the true target that entity stands for (scoring only); -1 none"),
    "carrying": Col("", "true while the robot holds a target"),
    "events": Col("", "what the robot did this step: a list of {kind, entity, dx_m, dy_m}; kind is one of "
                  "discover, claim, pickup, deliver, release, abandon, lapse, gone, unreachable, stuck, "
                  "wait (keeping its path while a teammate without right of way leaves), yield (backing "
                  "off and planning around a teammate that has it), make-way, fix; entity the id concerned "
                  "(null if none); dx_m, dy_m [m] the shift a position fix applied (null otherwise)",
                  convert=parse_events),
    "discovered": Col("", "targets discovered by the team so far"),
    "delivered": Col("", "targets delivered to the depot so far"),
}

ENTITIES = {
    "step": Col("step", "control step"),
    "robot": Col("", "whose object table the row is from; -1 the table all robots share (oracle)"),
    "entity": Col("", f"entity id, {ENTITY_ID}"),
    "label": Col("", "the object's colour label"),
    "x": Col("m", "entity x in the holder's estimated frame"),
    "y": Col("m", "entity y in the holder's estimated frame"),
    "status": Col("", "the entity's status in this table", names=STATUS_NAMES),
    "claimer": Col("", "robot that claimed it; -1 none"),
    "gone": Col("", "the holder looked and found it absent (kept, no longer pursued)"),
    "truth": Col("", "index of the true target the entity stands for (scoring only); -1 none"),
    "error": Col("m", "distance from where that target rests at this step; null without a target"),
}

PACKETS = {
    "step": Col("step", "step the packet went on the air (for a drop: the step of the drop)"),
    "queued": Col("step", "step its message was handed to the scheduler"),
    "sender": Col("", "sending robot"),
    "receiver": Col("", "receiving robot; -1 for a message dropped before it went out"),
    "pid": Col("", "the channel's packet number; -1 for a drop"),
    "kind": Col("", "message kind: semantic, claim, status, heartbeat or raw"),
    "fragment": Col("", "the packet is one fragment of a larger message"),
    "bits": Col("bit", "packet size on the air (for a drop: the message's size)"),
    "due": Col("step", "step it arrives, latency included; -1 for a drop"),
    "outcome": Col("", "delivered, corrupted (CRC rejects it), lost:loss, lost:burst, lost:range, "
                   "lost:blackout, or dropped:<why> at the queue (tail-drop, superseded, overflow)"),
}

# results.parquet: the run's identity and status, then metrics.json flattened; config keys are
# described by the config's own field descriptions
RESULTS = {
    "id": Col("", "run id (the run folder's name under runs/)"),
    "status": Col("", "ok (metrics.json written), failed (failed.json) or pending"),
    "error": Col("", "the failed run's error message; null otherwise"),
    "world": Col("", "world name"),
    "mode": Col("", "communication mode: semantic, raw, oracle (shared memory) or none"),
    "perception": Col("", "perception mode: realistic or ideal"),
    "robots": Col("", "team size"),
    "seed": Col("", "run seed: fixes the world layout, the sensor noise and the channel draws"),
    "completed": Col("", "every target was delivered before max_steps"),
    "steps": Col("step", "steps the episode ran (completion time when completed)"),
    "sim_time_s": Col("s", "simulated time"),
    "targets_total": Col("", "targets in the world"),
    "targets_delivered": Col("", "targets delivered to the depot"),
    "distance_m": Col("m", "distance travelled by the whole team"),
    "distance_m_by_robot": Col("m", "distance travelled per robot (JSON list)"),
    "comm_bits": Col("bit", "bits sent by the team (oracle: null, unmetered; none: 0)"),
    "discovery_step": Col("step", "step each target was first discovered, -1 never (JSON list)"),
    "delivery_step": Col("step", "step each target was delivered, -1 never (JSON list)"),
    "discovery_to_delivery_steps": Col("step", "median steps from a target's discovery to its delivery"),
    "explored_fraction": Col("", "fraction of the free floor the team's map covers, 0-1"),
    "ate_ekf_m": Col("m", "absolute trajectory error of the EKF pose, RMS over robots and steps"),
    "ate_odom_m": Col("m", "absolute trajectory error of wheel odometry alone"),
    "ate_dead_reckoning_m": Col("m", "absolute trajectory error of wheels and gyro without corrections"),
    "ate_icp_m": Col("m", "absolute trajectory error of KISS-ICP odometry"),
    "object_error_m": Col("m", "median distance of the final table's entities from their targets"),
    "object_error_mission_m": Col("m", "median entity error over the whole run"),
    "object_error_fitted_m": Col("m", "entity error after the best rigid fit of the robot's frame"),
    "anchor_error_m": Col("m", "median distance of shared-scene anchors from the true walls"),
    "anchor_error_fitted_m": Col("m", "anchor error after the best rigid fit of the robot's frame"),
    "edge_iou": Col("", "intersection over union of the fused edge cells and the true walls, 0-1"),
    "duplicate_entities": Col("", "entities at the end that stand for a target another entity stands for"),
    "duplicate_pursuits": Col("", "(step, target) pairs with two or more robots fetching it"),
    "status_regressions": Col("", "times an entity's status went backwards (should be 0)"),
    "max_duplicate_lifetime_steps": Col("step", "longest time a target was held twice in one table"),
    "position_fixes_by_robot": Col("", "position fixes accepted per robot (JSON list)"),
    "position_fix_error_median_m": Col("m", "median distance of a fix's measured position from the truth"),
    "position_fix_error_max_m": Col("m", "largest distance of a fix's measured position from the truth"),
    "detection_frames": Col("", "camera frames scored for detection"),
    "detection_visible_3m": Col("", "targets visible within 3 m over those frames"),
    "detection_recall_3m": Col("", "fraction of those that were detected, 0-1"),
    "detection_median_error_m": Col("m", "median detection position error (world frame)"),
    "detection_median_error_local_m": Col("m", "median detection position error relative to the robot"),
    "detection_false_positives": Col("", "detections kept as targets to fetch that are no free target: of no "
                                     "target, or of a carried or delivered one"),
    "phantom_pursuits": Col("step", "robot-steps spent fetching an entity that is no free target (none, "
                            "or one carried or delivered)"),
    "longest_stuck_spell_steps": Col("step", "longest run of steps a robot with a goal (not idle) stayed "
                                     "within 0.5 m of where the run began"),
    "longest_stuck_spell_steps_by_robot": Col("step", "that longest run per robot (JSON list)"),
    "wall_s": Col("s", "wall-clock time of the episode"),
}
# column prefixes of results.parquet: the part after the prefix names the key
RESULT_PREFIXES = {
    "comm_bits_by_kind.": Col("bit", "bits sent in this message section"),
    "comm_latency_steps.": Col("step", "median steps from queueing a message of this kind to its arrival"),
    "comm_dropped.": Col("", "messages the scheduler dropped before sending, for this reason"),
    "comm_lost.": Col("", "packet copies lost on the channel, for this reason"),
    "profile.": Col("s", "wall-clock time spent in this stage (run.profile)"),
    "provenance.packages.": Col("", "version of this package"),
    "provenance.": Col("", "where and when the run was made (testbed/provenance.py)"),
}
PROVENANCE = {
    "testbed_version": "testbed's version", "git_commit": "git commit of the checkout (null outside one)",
    "git_dirty": "the checkout had uncommitted changes to tracked files", "date_utc": "UTC date the run ended",
    "python": "Python version", "cpu": "host CPU model", "platform": "operating system and architecture",
}


def config_description(key: str) -> Col | None:
    """A config key's description (the field's own text), for the results' parameter columns."""
    from testbed.config import Config

    model, field = Config, None
    for part in key.split("."):
        fields = getattr(model, "model_fields", {})
        if part not in fields:
            return None
        field = fields[part]
        model = field.annotation
    text = field.description or ""
    unit = text[text.rfind("[") + 1:-1] if text.endswith("]") and "[" in text else ""
    return Col(unit, f"config {key}" + (f": {text}" if text else ""))


def result_column(name: str) -> Col:
    if name in RESULTS:
        return RESULTS[name]
    for prefix, col in RESULT_PREFIXES.items():
        if name.startswith(prefix):
            rest = name[len(prefix):]
            meaning = PROVENANCE.get(rest, col.meaning)
            return Col(col.unit, f"{meaning} ({rest})" if rest not in PROVENANCE else meaning)
    return config_description(name) or Col("", UNDOCUMENTED)


def _coded(column: pa.ChunkedArray | pa.Array, col: Col) -> pa.Array:
    if col.names is not None:   # integer codes -> the fixed list of names (the same in every row group)
        codes = pa.array(column.to_numpy(zero_copy_only=False).astype("int8"))
        return pa.DictionaryArray.from_arrays(codes, pa.array(col.names))
    return column


def shape(table: pa.Table, columns: dict[str, Col] | None, name: str, describe=None) -> pa.Table:
    """The table with its code columns as names, events structured, and every field's metadata;
    `describe(name)` (or `columns`) gives a column's Col."""
    from testbed.provenance import provenance

    look = describe or (lambda c: (columns or {}).get(c, Col("", UNDOCUMENTED)))
    arrays, fields = [], []
    for field, column in zip(table.schema, table.columns):
        col = look(field.name)
        if col.convert is not None:
            column = col.convert(column.to_pylist())
        else:
            column = _coded(column, col)
        arrays.append(column)
        meta = {"unit": col.unit, "description": col.meaning}
        if col.names is not None:
            meta["codes"] = json.dumps(list(col.names))
        fields.append(pa.field(field.name, column.type, nullable=True, metadata=meta))
    meta = {"testbed.table": name, "testbed.provenance": json.dumps(provenance())}
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))


def codes(names, col: Col) -> np.ndarray:
    """A code column read back as names (e.g. entity status) as its integer codes again, for
    code that works on codes (testbed.scoring.trace_checks)."""
    index = {n: i for i, n in enumerate(col.names)}
    return np.array([index[n] for n in names], dtype=np.int64)


def describe(path: str | Path) -> list[dict]:
    """name, type, unit and description of every column of a Parquet file (its metadata)."""
    import pyarrow.parquet as pq

    schema = pq.read_schema(path)
    out = []
    for f in schema:
        meta = {k.decode(): v.decode() for k, v in (f.metadata or {}).items()}
        out.append({"name": f.name, "type": str(f.type), "unit": meta.get("unit", ""),
                    "description": meta.get("description", "")})
    return out
