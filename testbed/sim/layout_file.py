"""layout.json: a run's world as it was built (boundary, depot, every obstacle, the user's
models, the targets and the start poses), so plots and replays draw it without rerunning the
generator."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from testbed.config import Box, Pose2D
from testbed.sim.layout import Layout

LAYOUT_FILE = "layout.json"


@dataclass
class Placed:
    """A user's model as placed in the world: its file, pose and planning footprint."""
    path: str
    x: float
    y: float
    yaw: float
    footprint: tuple[float, float]


def to_dict(layout: Layout, models=()) -> dict:
    return {
        "size": list(layout.size),
        "depot": list(layout.depot),
        "boxes": [{"kind": b.kind, "x": b.x, "y": b.y, "sx": b.sx, "sy": b.sy, "height": b.height}
                  for b in layout.boxes],
        "models": [{"path": m.path, "x": m.x, "y": m.y, "yaw": m.yaw, "footprint": list(m.footprint)}
                   for m in models],
        "footprints": [list(r) for r in layout.footprints],
        "targets": [{"x": x, "y": y, "label": label} for x, y, label in layout.targets],
        "starts": [{"x": s.x, "y": s.y, "yaw": s.yaw} for s in layout.starts],
    }


def write(path: Path, layout: Layout, models=()) -> None:
    tmp = Path(str(path) + ".part")
    tmp.write_text(json.dumps(to_dict(layout, models), indent=1) + "\n")
    tmp.replace(path)


def read(path: Path) -> tuple[Layout, list[Placed]]:
    d = json.loads(Path(path).read_text())
    layout = Layout(size=tuple(d["size"]), depot=tuple(d["depot"]),
                    boxes=[Box(**b) for b in d["boxes"]],
                    footprints=[tuple(r) for r in d["footprints"]],
                    targets=[(t["x"], t["y"], t["label"]) for t in d["targets"]],
                    starts=[Pose2D(**s) for s in d["starts"]])
    models = [Placed(m["path"], m["x"], m["y"], m["yaw"], tuple(m["footprint"])) for m in d["models"]]
    return layout, models


def of_run(run_dir: Path, cfg=None) -> tuple[Layout, list]:
    """A run's layout and its placed models: its layout.json, or for a run made before the
    file, regenerated from the run's config (cfg, else its config.yaml) and seed exactly as the
    episode made it (the models then as the config names them)."""
    if (Path(run_dir) / LAYOUT_FILE).exists():
        return read(Path(run_dir) / LAYOUT_FILE)
    if cfg is None:
        from testbed import config

        cfg = config.validate(config.read_yaml(Path(run_dir) / "config.yaml"))
    from testbed.sim import layout as layout_mod
    from testbed.sim.seeds import Seeds

    world_rng = Seeds.split(cfg.run.seed, cfg.run.robots).world
    return layout_mod.generate(cfg.world, cfg.run.robots, world_rng), list(cfg.world.models)
