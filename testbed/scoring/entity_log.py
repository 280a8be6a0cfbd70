"""Per-step log of every robot's object table, written beside the trace as entities.parquet.

One row per (step, robot, entity): entity id, label, x, y (the holder's estimated frame),
status, claimer, `gone` (the robot looked and found it absent: it is kept, statuses never go
back, but no longer pursued), and, for scoring only, `truth`: the index of the true target the
entity stands for, -1 for none, and `error`: the entity's distance [m] from where that target
rests at this step (null in the file, NaN in memory, without a target).

Choices:
- Oracle mode: all robots share one table, so it is logged once per step with robot = -1.
- `truth` follows the entity: it is decided when the entity is first in a robot's table (or,
  while it is -1, at every step until it is found), as the nearest true target of the same
  label within the gate, and kept after that. An entity's identity is the target it was made
  for: its position may later move away from that target (a box pushed along by a robot is
  re-detected as a new entity, a lapsed load is moved to its silent carrier's last place), and
  re-matching by position would then hand the target to the newer entity and make the older
  one's status look like it went backwards; kept, the two are one target held twice (a
  duplicate), which is what they are. It is kept per entity object, so it survives a merge
  that re-keys the object under the lower id (ObjectTable.merge).
- Distances are measured from where the targets *rest*: a target on the floor rests where it
  is now; a carried or delivered one where it last lay on the floor (a dropped load rests
  where it fell). Entities keep the place the target was seen at, so comparing with the
  carrier or the depot would lose them in transport.
- Cheap, it runs every step: columns are plain lists extended per robot.
- Bounded over long runs when given a path (an episode run into a folder): every FLUSH_ROWS
  rows go to `<path>.part` as a Parquet row group and leave memory, except the six columns
  the trace checks need (step, robot, status, truth, gone, error: 14 bytes a row, `metric_columns()`);
  `write(path)` finishes the file and renames it into place. The file holds the same table.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from testbed import tables
from testbed.trace import ParquetStream, finish_table

COLUMNS = ("step", "robot", "entity", "label", "x", "y", "status", "claimer", "gone", "truth", "error")
METRIC_TYPES = {"step": np.int32, "robot": np.int16, "status": np.int8, "truth": np.int16,
                "gone": np.bool_, "error": np.float32}   # as in table()
FLUSH_ROWS = 8192


class EntityLog:
    def __init__(self, target_labels, gate_m: float, path: Path | None = None, flush_rows: int = FLUSH_ROWS):
        self.labels = np.asarray(list(target_labels), dtype=object)
        self.gate = gate_m
        self.rest = np.full((len(self.labels), 2), np.nan)
        self.columns: dict[str, list] = {c: [] for c in COLUMNS}   # rows not yet written
        self.stream = ParquetStream(path) if path is not None else None
        self.flush_rows = flush_rows
        self._written: list[dict[str, np.ndarray]] = []   # metric columns of the rows written
        # (robot, id(entity object)) -> (truth, the object: held, so its id() is never reused)
        self._truth: dict[tuple[int, int], tuple[int, object]] = {}

    def record(self, step: int, agents, true_xy: np.ndarray, on_floor: np.ndarray) -> None:
        """Log every table once: agents sharing a table (oracle) are logged as robot -1."""
        floor = np.asarray(on_floor, bool)
        self.rest[floor] = np.asarray(true_xy, dtype=np.float64).reshape(-1, 3)[floor, :2]
        tables = {id(a.know.objects): a for a in agents}
        shared = len(tables) < len(agents)
        for a in tables.values():
            self._record_table(step, -1 if shared else a.id, a.know.objects)
        if self.stream is not None and len(self.columns["step"]) >= self.flush_rows:
            self._flush()

    def _flush(self) -> None:
        self._written.append({k: np.asarray(self.columns[k], dtype=t) for k, t in METRIC_TYPES.items()})
        self.stream.write(self.table())
        self.columns = {c: [] for c in COLUMNS}

    @property
    def rows_in_memory(self) -> int:
        return len(self.columns["step"])

    def metric_columns(self) -> dict[str, np.ndarray]:
        """step, robot, status and truth of every row logged, for the trace checks."""
        parts = self._written + [{k: np.asarray(self.columns[k], dtype=t) for k, t in METRIC_TYPES.items()}]
        return {k: np.concatenate([p[k] for p in parts]) for k in METRIC_TYPES}

    def _record_table(self, step: int, robot: int, objects) -> None:
        ents = list(objects.entities.values())
        if not ents:
            return
        truth = self._match(robot, ents)
        c = self.columns
        n = len(ents)
        c["step"].extend([step] * n)
        c["robot"].extend([robot] * n)
        c["entity"].extend([e.id for e in ents])
        c["label"].extend([e.label for e in ents])
        c["x"].extend([e.x for e in ents])
        c["y"].extend([e.y for e in ents])
        c["status"].extend([int(e.status) for e in ents])
        c["claimer"].extend([e.claimer for e in ents])
        c["gone"].extend([e.id in objects.gone for e in ents])
        c["truth"].extend(truth)
        # distance to where the entity's target rests now; NaN for entities of no target
        rest = self.rest[np.maximum(truth, 0)] if len(self.labels) else np.full((n, 2), np.nan)
        err = np.hypot(*(np.array([(e.x, e.y) for e in ents]) - rest).T)
        c["error"].extend(np.where(np.asarray(truth) >= 0, err, np.nan).tolist())

    def _match(self, robot: int, ents) -> list[int]:
        known = [self._truth.get((robot, id(e)), (-1, None))[0] for e in ents]
        todo = [i for i, k in enumerate(known) if k < 0]
        if not todo or len(self.labels) == 0:
            return known
        new = [ents[i] for i in todo]
        xy = np.array([(e.x, e.y) for e in new])
        d = np.hypot(xy[:, None, 0] - self.rest[None, :, 0], xy[:, None, 1] - self.rest[None, :, 1])
        d[np.array([e.label for e in new], dtype=object)[:, None] != self.labels[None]] = np.inf
        d[np.isnan(d)] = np.inf
        best = d.argmin(axis=1)
        hit = d[np.arange(len(new)), best] <= self.gate
        for i, e, k, ok in zip(todo, new, best.tolist(), hit.tolist()):
            if ok:
                known[i] = k
                self._truth[(robot, id(e))] = (k, e)
        return known

    def table(self) -> pa.Table:
        c = self.columns
        return tables.shape(pa.table({
            "step": pa.array(c["step"], pa.int32()), "robot": pa.array(c["robot"], pa.int16()),
            "entity": pa.array(c["entity"], pa.int64()), "label": pa.array(c["label"], pa.string()),
            "x": pa.array(c["x"], pa.float32()), "y": pa.array(c["y"], pa.float32()),
            "status": pa.array(c["status"], pa.int8()), "claimer": pa.array(c["claimer"], pa.int16()),
            "gone": pa.array(c["gone"], pa.bool_()), "truth": pa.array(c["truth"], pa.int16()),
            "error": pa.array(c["error"], pa.float32(), from_pandas=True),   # NaN: null
        }), tables.ENTITIES, "entities")   # status as names, units and meanings

    def write(self, path: Path) -> None:
        """Write the log to path; a streamed log (to that path) is finished instead."""
        finish_table(self.stream, self.table(), path)
