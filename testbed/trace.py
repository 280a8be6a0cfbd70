"""Per-step, per-robot trace kept in columns and written as Parquet."""
from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq


class Trace:
    def __init__(self):
        self.columns: dict[str, list] = defaultdict(list)
        self.rows = 0

    def add(self, **row) -> None:
        for k, v in row.items():
            self.columns[k].append(v)
        self.rows += 1

    def table(self) -> pa.Table:
        return pa.table(dict(self.columns))

    def write(self, path: Path) -> None:
        tmp = Path(str(path) + ".part")
        pq.write_table(self.table(), tmp, compression="zstd")
        os.replace(tmp, path)
