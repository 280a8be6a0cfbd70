"""Per-step, per-robot trace kept in columns and written as Parquet.

In memory (no path): every row stays in `columns` until `write`. Streamed (a path): at the end
of a step (`end_step`) the rows held are written to `<path>.part` as a Parquet row group once
there are `flush_rows` of them, so a long episode holds at most about that many rows;
`write(path)` (or `close`) writes the rest and renames the file into place, so an interrupted
run leaves a .part file and never a half-written trace.parquet. Both give the same table:
the column types are those inferred from the first rows written.

Metrics over the rows that are sums of per-step figures are folded in as the rows leave
memory: `per_step` maps a name to a function of a columns mapping, applied to whole steps
only; `totals()` adds them up over everything added."""
from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path
from typing import Callable, Mapping

import pyarrow as pa
import pyarrow.parquet as pq

from testbed import tables

FLUSH_ROWS = 2048


def part_path(path: Path) -> Path:
    return Path(str(path) + ".part")


def write_table_atomic(table: pa.Table, path: Path) -> None:
    tmp = part_path(Path(path))
    pq.write_table(table, tmp, compression="zstd")
    os.replace(tmp, path)


def finish_table(stream: "ParquetStream | None", table: pa.Table, path: Path) -> None:
    """Write a table to path atomically, or, if it was streamed (to that path), finish the
    stream with its last rows."""
    if stream is not None:
        stream.check(path)
        stream.close(table)
    else:
        write_table_atomic(table, path)


class ParquetStream:
    """A Parquet file written one row group at a time to `<path>.part`, renamed to `path` by
    `close`. The first table written fixes the schema."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.done = False
        self._writer: pq.ParquetWriter | None = None

    @property
    def schema(self) -> pa.Schema | None:
        return self._writer.schema if self._writer is not None else None

    def write(self, table: pa.Table) -> None:
        if self._writer is None:
            self._writer = pq.ParquetWriter(part_path(self.path), table.schema, compression="zstd")
        self._writer.write_table(table)

    def close(self, rest: pa.Table) -> None:
        """Write the last rows (`rest`, possibly empty) and put the file in place."""
        if self.done:
            return
        if self._writer is None:   # all rows in one go: the same file as an in-memory write
            write_table_atomic(rest, self.path)
        else:
            if rest.num_rows:
                self._writer.write_table(rest)
            self._writer.close()
            os.replace(part_path(self.path), self.path)
        self.done = True

    def check(self, path: Path) -> None:
        if Path(path) != self.path:
            raise ValueError(f"this log streams to {self.path}, not {path}")


class Trace:
    """Rows added as keyword arguments; the file's columns are described by `schema` (a
    testbed.tables column map, the per-robot step trace's by default) under the table `name`."""

    def __init__(self, path: Path | None = None, flush_rows: int = FLUSH_ROWS,
                 per_step: Mapping[str, Callable[[Mapping], float]] | None = None,
                 schema: Mapping[str, tables.Col] = tables.TRACE, name: str = "trace"):
        self.columns: dict[str, list] = defaultdict(list)   # rows not yet written
        self.rows = 0                                      # all rows added
        self.stream = ParquetStream(path) if path is not None else None
        self.flush_rows = flush_rows
        self.per_step = dict(per_step or {})
        self._folded = {k: 0 for k in self.per_step}
        self.schema, self.name = dict(schema), name
        self._raw_schema: pa.Schema | None = None   # the types of the rows, fixed by the first written

    @property
    def buffered(self) -> int:
        """Rows held in memory."""
        return len(next(iter(self.columns.values()), ()))

    def add(self, **row) -> None:
        for k, v in row.items():
            self.columns[k].append(v)
        self.rows += 1

    def end_step(self) -> None:
        """The step's rows are complete: write them out if enough are held (streamed only)."""
        if self.stream is not None and not self.stream.done and self.buffered >= self.flush_rows:
            for k, fn in self.per_step.items():
                self._folded[k] += fn(self.columns)
            self.stream.write(self.table())
            self.columns = defaultdict(list, {k: [] for k in self.columns})

    def totals(self) -> dict:
        """The per_step figures summed over every row added."""
        return {k: self._folded[k] + fn(self.columns) for k, fn in self.per_step.items()}

    def table(self) -> pa.Table:
        """The rows held, as the file stores them (testbed.tables.shape)."""
        raw = pa.table(dict(self.columns), schema=self._raw_schema)
        if self.stream is not None and self._raw_schema is None:
            self._raw_schema = raw.schema
        shaped = tables.shape(raw, self.schema, self.name)
        written = self.stream.schema if self.stream is not None else None
        return shaped.cast(written) if written is not None else shaped

    def write(self, path: Path) -> None:
        """Write the trace to path; a streamed trace (to that path) is finished instead."""
        finish_table(self.stream, self.table(), path)
