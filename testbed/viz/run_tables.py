"""A finished run's folder as the replays read it: its layout, its trace, entity and packet logs,
and where each true target was at each step (rebuilt from the trace: carried along with the
robot holding it, parked in the depot once delivered)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from testbed.sim import layout_file

NEEDED = ("trace.parquet", "config.yaml")


class RunFolderError(ValueError):
    """A folder that is not a finished run (or a sweep without a run chosen)."""


def resolve_run_dir(path: Path, run_id: str | None) -> Path:
    """A run folder, or a sweep folder and one of its runs' ids (DIR/runs/ID)."""
    path = Path(path)
    runs = path / "runs"
    if run_id is not None:
        if not runs.is_dir():
            raise RunFolderError(f"{path} is not a sweep folder (no runs/ in it): --run is for sweeps")
        path = runs / run_id
        if not path.is_dir():
            known = sorted(p.name for p in runs.iterdir() if p.is_dir())
            raise RunFolderError(f"no run {run_id!r} in {runs} (runs: {', '.join(known[:8]) or 'none'}"
                                 f"{', ...' if len(known) > 8 else ''})")
    elif runs.is_dir() and not (path / "trace.parquet").exists():
        known = sorted(p.name for p in runs.iterdir() if p.is_dir())
        raise RunFolderError(f"{path} is a sweep folder: give --run ID (e.g. {known[0] if known else 'ID'})")
    missing = [n for n in NEEDED if not (path / n).exists()]
    if missing:
        raise RunFolderError(f"{path} is not a finished run folder (no {', '.join(missing)})")
    return path


def _columns(path: Path) -> dict[str, np.ndarray]:
    if not path.exists():
        return {}
    t = pq.read_table(path)
    return {name: np.asarray(t.column(name).to_numpy(zero_copy_only=False)) for name in t.schema.names}


@dataclass
class RunTables:
    dir: Path
    cfg: object
    layout: object
    models: list
    trace: dict[str, np.ndarray]
    entities: dict[str, np.ndarray]
    packets: dict[str, np.ndarray]
    steps: np.ndarray = field(init=False)          # the steps played, ascending
    robots: list[int] = field(init=False)

    def __post_init__(self):
        self.steps = np.unique(self.trace["step"])
        self.robots = sorted(int(r) for r in np.unique(self.trace["robot"]))

    @classmethod
    def load(cls, run_dir: Path) -> "RunTables":
        from testbed import config

        run_dir = Path(run_dir)
        cfg = config.validate(config.read_yaml(run_dir / "config.yaml"))
        layout, models = layout_file.of_run(run_dir, cfg)
        return cls(run_dir, cfg, layout, models, _columns(run_dir / "trace.parquet"),
                   _columns(run_dir / "entities.parquet"), _columns(run_dir / "packets.parquet"))

    def rows(self, table: dict, step: int) -> np.ndarray:
        """Indices of a table's rows at this step."""
        return np.flatnonzero(table["step"] == step) if table else np.zeros(0, int)

    def robot_rows(self, step: int) -> dict[int, int]:
        """robot -> its trace row at this step."""
        idx = self.rows(self.trace, step)
        return {int(self.trace["robot"][k]): int(k) for k in idx}

    def target_track(self) -> "TargetTrack":
        return TargetTrack(self)


class TargetTrack:
    """Each true target's place and state (floor, carried, delivered) step by step, from the
    trace: a robot carrying with target_truth k holds target k; when it stops carrying and the
    team's delivered count rose, the target lies in the depot, otherwise where the robot let go."""

    def __init__(self, run: RunTables):
        lay = run.layout
        self.labels = [lb for _, _, lb in lay.targets]
        self.xy = np.array([(x, y) for x, y, _ in lay.targets], float).reshape(-1, 2)
        self.state = ["floor"] * len(self.labels)
        self.holder = [-1] * len(self.labels)
        self.claimer = [-1] * len(self.labels)
        self._held: dict[int, int] = {}     # robot -> target it holds
        self._delivered = 0
        x0, y0, x1, _ = lay.depot
        size = run.cfg.world.targets.size
        per_row = max(int((x1 - x0 - 0.2) / (size + 0.1)), 1)
        self._slot = lambda n: (x0 + 0.15 + size / 2 + (n % per_row) * (size + 0.1),
                                y0 + 0.15 + size / 2 + (n // per_row) * (size + 0.1))
        self.run = run

    def advance(self, step: int) -> None:
        tr, rows = self.run.trace, self.run.robot_rows(step)
        delivered = max((int(tr["delivered"][k]) for k in rows.values()), default=self._delivered)
        self.claimer = [-1] * len(self.labels)
        for r, k in rows.items():
            truth, carrying = int(tr["target_truth"][k]), bool(tr["carrying"][k])
            pose = (float(tr["x_true"][k]), float(tr["y_true"][k]))
            held = self._held.get(r)
            if held is not None and not carrying:           # let go: delivered or dropped
                del self._held[r]
                if delivered > self._delivered:
                    self.xy[held] = self._slot(self._delivered)
                    self.state[held] = "delivered"
                    self._delivered += 1
                else:
                    self.xy[held] = pose
                    self.state[held] = "floor"
                self.holder[held] = -1
            if carrying and 0 <= truth < len(self.labels):
                self._held[r] = truth
                self.state[truth], self.holder[truth] = "carried", r
                self.xy[truth] = pose
            elif not carrying and 0 <= truth < len(self.labels) and self.state[truth] == "floor":
                self.claimer[truth] = r                     # its goal: pursued, not yet held
