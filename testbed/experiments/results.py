"""Run folders as table rows: flatten a run's metrics into columns and read/write the tidy
results table (Parquet). Shared by the sweep (which writes it) and the report (which reads it)."""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Iterable

FAILED = "failed.json"
PARAMS = "params.json"
# sweep parameters that metrics.json also reports under a short name: one column, the short one
SHORT_NAMES = {"run.mode": "mode", "run.robots": "robots", "run.seed": "seed"}
# metrics that repeat a sweep parameter: dropped where the parameter's column is there
REPEATS = {"perception": "perception.mode"}


def tidy(row: dict) -> dict:
    """The row without a column that repeats another (run.mode and mode, ...)."""
    row = dict(row)
    for long, short in SHORT_NAMES.items():
        if long in row:
            value = row.pop(long)
            if row.get(short) is None:
                row[short] = value
    for short, long in REPEATS.items():
        if long in row and short in row and row[short] in (None, row[long]):
            del row[short]
    return row


def flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    """Scalars stay, nested dicts become 'key.sub' columns, lists become JSON strings, so
    metrics added later (comm_bits_by_kind, ate_*) need no code here."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        elif isinstance(v, (list, tuple)):
            out[key] = json.dumps(v)
        else:
            out[key] = v
    return out


def read_json(path: Path) -> dict | None:
    """The JSON object in path; None when it is missing, unreadable, truncated or not an object."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError):   # ValueError: bad JSON or bytes that are not UTF-8
        return None
    return data if isinstance(data, dict) else None


def write_json(path: Path, data: dict) -> None:
    write_atomic(Path(path), json.dumps(data, indent=2) + "\n")


def write_atomic(path: Path, data: str | bytes) -> None:
    tmp = path.with_name(path.name + ".part")
    tmp.write_bytes(data.encode() if isinstance(data, str) else data)
    os.replace(tmp, path)


def run_status(run_dir: Path) -> str:
    """ok (metrics.json written last, so the run finished), failed, or pending; a metrics.json
    that does not parse (truncated, overwritten) is not a finished run."""
    if read_json(run_dir / "metrics.json") is not None:
        return "ok"
    return "failed" if (run_dir / FAILED).is_file() else "pending"


def read_run(run_dir: Path) -> dict[str, Any]:
    """One row: id, status, error, the sweep parameters (params.json) and flat metrics."""
    run_dir = Path(run_dir)
    status = run_status(run_dir)
    meta = read_json(run_dir / PARAMS) or {}
    row: dict[str, Any] = {"id": meta.get("id", run_dir.name), "status": status, "error": None}
    row.update(meta.get("params", {}))
    if status == "ok":
        row.update(flatten(read_json(run_dir / "metrics.json") or {}))
    elif status == "failed":
        row["error"] = (read_json(run_dir / FAILED) or {}).get("error", "unknown error")
    return tidy(row)


def _column(values: list) -> "pa.Array":
    import pyarrow as pa

    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed types (e.g. a grid of str and int)
        return pa.array([None if v is None else json.dumps(v) for v in values])


def write_table(rows: Iterable[dict], path: Path) -> None:
    """Columns are the union of all rows' keys in first-seen order (a column that repeats
    another left out); missing cells are null; every column described (testbed.tables)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from testbed import tables

    rows = [tidy(r) for r in rows]
    names: dict[str, None] = {}
    for r in rows:
        names.update(dict.fromkeys(r))
    table = pa.table({n: _column([r.get(n) for r in rows]) for n in names})
    table = tables.shape(table, None, "results", describe=tables.result_column)
    tmp = path.with_name(path.name + ".part")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def read_table(path: Path) -> list[dict]:
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()
